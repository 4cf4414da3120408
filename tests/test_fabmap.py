import numpy as np
import pytest

from spacp.metrics import precision_recall
from spacp.place_recognition import ChowLiuTree, FabMap
from spacp.place_recognition.fabmap import fabmap_log_likelihood


def _tree_samples(n_words=25, n=4000, seed=0):
    """Observations drawn from a known tree: each word copies its parent with prob 0.9."""
    rng = np.random.default_rng(seed)
    parent = np.full(n_words, -1)
    for q in range(1, n_words):
        parent[q] = rng.integers(0, q)
    Z = np.zeros((n, n_words), bool)
    Z[:, 0] = rng.random(n) < 0.5
    for q in range(1, n_words):
        flip = rng.random(n) < 0.1
        Z[:, q] = Z[:, parent[q]] ^ flip
    return Z, parent


def test_chow_liu_recovers_the_tree():
    Z, parent = _tree_samples()
    tree = ChowLiuTree().fit(Z)
    true = {frozenset((int(p), q)) for q, p in enumerate(parent) if p >= 0}
    got = {frozenset(map(int, e)) for e in tree.edges()}
    assert got == true
    # conditionals follow the smoothing rule
    child = 5
    p = tree.parent_[child]
    zp = Z[:, p]
    expected = 0.98 * (Z[zp, child].sum() / zp.sum()) + 0.01
    assert tree.p_given_parent_[child, 1] == pytest.approx(expected)
    np.testing.assert_allclose(tree.marginal_, 0.98 * Z.mean(0) + 0.01)


def test_independent_words_get_no_parent():
    rng = np.random.default_rng(1)
    a = rng.random(800) < 0.5
    Z = np.stack([a, a, rng.random(800) < 0.5, np.zeros(800, bool)], axis=1)
    # (a constant word has a small spurious MI, ~0.01, from the smoothed marginals)
    tree = ChowLiuTree(lower_info_bound=0.02).fit(Z)
    assert tree.edges().tolist() in ([[0, 1]], [[1, 0]])
    assert tree.parent_[2] == -1 and tree.parent_[3] == -1


def test_true_place_ranks_first_on_synthetic_observations():
    Z, _ = _tree_samples(n_words=40, seed=2)
    tree = ChowLiuTree().fit(Z[:2000])
    places = Z[2000:2030]
    rng = np.random.default_rng(3)
    # queries: every word the place has is seen with probability 0.8, no false detections
    queries = places & (rng.random(places.shape) < 0.8)
    ll, new = fabmap_log_likelihood(queries, places, tree, p_z_given_e=0.8, p_z_given_not_e=0.0)
    ranks_first = (ll.argmax(axis=1) == np.arange(30)).mean()
    assert ranks_first > 0.8
    assert ll.shape == (30, 30) and new.shape == (30,)


def test_mean_field_and_sampled_posteriors_on_the_route(small_route):
    from spacp.datasets import make_route

    db = make_route(n_frames=40, image_size=(120, 214), conditions=("summer",), random_state=0)["summer"]
    again = make_route(n_frames=40, image_size=(120, 214), conditions=("summer",), random_state=0,
                       traversal=1)["summer"]
    for model in ("mean_field", "sampled"):
        fm = FabMap(n_words=128, new_place=model, n_samples=200, random_state=0).fit(db)
        post = fm.log_posterior(fm.transform(again))
        np.testing.assert_allclose(np.exp(post).sum(axis=1), 1.0)
        S = fm.decision_function(again)
        assert S.shape == (40, 40)
        assert precision_recall(S, tolerance=2).max_f_score() > 0.8


def test_separate_training_images(small_route):
    fm = FabMap(n_words=64, random_state=0).fit(small_route["summer"][:20],
                                                  training_images=small_route["fall"][:20])
    assert fm.training_observations_.shape[0] == 20
    assert fm.database_features_.shape == (20, fm.vocabulary_.n_words_)
