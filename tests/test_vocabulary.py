import cv2
import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.utils.estimator_checks import parametrize_with_checks

from spacp import HierarchicalVocabulary, SuperpixelDescriptor, SuperpixelSegmenter
from spacp.vocabulary import SuperpixelFeatures, WordMap


def _blobs(n=3000, d=6, k=40, seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.random((k, d)) * 10
    return (centres[rng.integers(0, k, n)] + rng.standard_normal((n, d)) * 0.3).astype(np.float32)


def _slow_descend(voc, x):
    node = 0
    while voc.node_n_children_[node] > 0:
        f, n = voc.node_first_child_[node], voc.node_n_children_[node]
        d = [((x - voc.node_centers_[c]) ** 2).sum() for c in range(f, f + n)]
        node = f + int(np.argmin(d))
    return voc.node_word_[node]


def test_tree_shape_and_greedy_descent():
    X = _blobs()
    voc = HierarchicalVocabulary(n_words=81, depth=4, random_state=0).fit(X)
    assert voc.branching_ == 3 and voc.n_words_ <= 81
    assert voc.cluster_centers_.shape == (voc.n_words_, X.shape[1])
    words = voc.predict(X)
    np.testing.assert_array_equal(words[:200], [_slow_descend(voc, x) for x in X[:200]])
    np.testing.assert_array_equal(np.bincount(words, minlength=voc.n_words_), voc.word_counts_)
    assert voc.word_counts_.sum() == len(X) and (voc.word_counts_ > 0).all()
    # every internal node has at most `branching` children, the tree is at most 4 deep
    assert voc.node_n_children_.max() <= 3
    depth = {0: 0}
    for node in range(len(voc.node_centers_)):
        f, n = voc.node_first_child_[node], voc.node_n_children_[node]
        for c in range(f, f + n):
            depth[c] = depth[node] + 1
    assert max(depth.values()) <= 4


def test_leaves_numbered_depth_first():
    voc = HierarchicalVocabulary(n_words=16, depth=2, random_state=1).fit(_blobs())

    def leaves(node):
        if voc.node_n_children_[node] == 0:
            return [voc.node_word_[node]]
        f, n = voc.node_first_child_[node], voc.node_n_children_[node]
        return [w for c in range(f, f + n) for w in leaves(c)]

    assert leaves(0) == list(range(voc.n_words_))


def test_leaf_centres_are_their_members_means():
    X = _blobs(seed=2)
    voc = HierarchicalVocabulary(n_words=27, depth=3, random_state=0).fit(X)
    words = voc.predict(X)
    # at the last level the k-means centre is the mean of a sample of the node's points:
    # with fewer points than the sample size, exactly the mean of its members
    for w in range(voc.n_words_):
        np.testing.assert_allclose(voc.cluster_centers_[w], X[words == w].mean(0), atol=1e-3)


def test_small_nodes_become_leaves_and_word_cap():
    X = _blobs(n=5)
    with pytest.raises(ValueError, match="not even the root can be split"):  # 10 > 5
        HierarchicalVocabulary(n_words=10000, random_state=0).fit(X)
    assert HierarchicalVocabulary(n_words=625, random_state=0).fit(X).n_words_ == 5  # 5 x 1
    for n_words, depth in ((1, 4), (8, 4), (8, 3), (100, 2)):
        voc = HierarchicalVocabulary(n_words=n_words, depth=depth, random_state=0).fit(_blobs())
        assert 1 <= voc.n_words_ <= n_words
    assert HierarchicalVocabulary(n_words=8, depth=3, random_state=0).fit(_blobs()).n_words_ == 8
    voc = HierarchicalVocabulary(n_words=1, random_state=0).fit(_blobs())
    assert (voc.predict(_blobs(seed=5)) == 0).all()


def test_identical_points_stay_one_leaf():
    X = np.ones((500, 4), np.float32)
    voc = HierarchicalVocabulary(n_words=81, random_state=0).fit(X)
    assert voc.n_words_ == 1


def test_deterministic_and_parallel():
    X = _blobs(n=200000, d=8, k=300)
    a = HierarchicalVocabulary(n_words=256, random_state=7).fit(X)
    b = HierarchicalVocabulary(n_words=256, random_state=7, n_jobs=2).fit(X)
    np.testing.assert_array_equal(a.node_centers_, b.node_centers_)
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    c = HierarchicalVocabulary(n_words=256, random_state=8).fit(X)
    assert not np.array_equal(a.node_centers_, c.node_centers_)


def _features(images, n_segments=40):
    segs = SuperpixelSegmenter(n_segments=n_segments).transform(images)
    return [SuperpixelFeatures(s, d) for s, d in zip(segs, SuperpixelDescriptor().transform(segs))]


def _slow_patches(features, words, n_words, p):
    total = np.zeros((n_words, p, p, 3))
    weight = np.zeros((n_words, p, p))
    offset = 0
    for f in features:
        seg = f.segmentation
        image = seg.image.astype(np.float32) / 255.0
        for k in range(seg.n_segments):
            r0, c0, r1, c1 = seg.bbox[k]
            crop = cv2.resize(image[r0:r1, c0:c1], (p, p), interpolation=cv2.INTER_LINEAR)
            mask = cv2.resize((seg.labels[r0:r1, c0:c1] == k).astype(np.uint8), (p, p),
                              interpolation=cv2.INTER_NEAREST_EXACT).astype(float)
            w = words[offset + k]
            total[w] += crop * mask[:, :, None]
            weight[w] += mask
        offset += seg.n_segments
    return total, weight


def test_word_patches_are_weighted_mean_crops(small_route):
    feats = _features(list(small_route["summer"][:3]))
    voc = HierarchicalVocabulary(n_words=16, depth=2, patch_size=8, random_state=0).fit(feats)
    assert voc.word_patches_.shape == (voc.n_words_, 8, 8, 3)
    words = np.concatenate(voc.predict(feats))
    total, weight = _slow_patches(feats, words, voc.n_words_, 8)
    covered = weight > 0
    ref = total[covered] / weight[covered][:, None]
    np.testing.assert_allclose(voc.word_patches_[covered], ref, atol=0.03)
    assert voc.word_patches_.min() >= 0 and voc.word_patches_.max() <= 1


def test_transform_gives_word_maps(small_route):
    feats = _features(list(small_route["winter"][:2]))
    voc = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(feats)
    maps = voc.transform(feats)
    assert all(isinstance(m, WordMap) for m in maps) and maps[0].n_words == voc.n_words_
    assert maps[0].image().shape == feats[0].segmentation.labels.shape
    assert isinstance(voc.transform(feats[0]), WordMap)
    plain = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(
        np.concatenate([f.descriptors for f in feats]))
    assert plain.word_patches_ is None


def test_predict_on_many_159_dim_descriptors():
    voc = HierarchicalVocabulary(n_words=625, random_state=0).fit(_blobs(n=20000, d=159, k=700))
    X = _blobs(n=100000, d=159, k=700, seed=3)
    assert voc.predict(X).shape == (100000,)


def test_errors():
    with pytest.raises(NotFittedError):
        HierarchicalVocabulary().predict(np.zeros((2, 3), np.float32))
    voc = HierarchicalVocabulary(n_words=4, depth=2, random_state=0).fit(_blobs())
    with pytest.raises(ValueError, match="X has 5 features, but HierarchicalVocabulary is "
                                         "expecting 6 features"):
        voc.predict(np.zeros((2, 5), np.float32))
    bad = _blobs()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        HierarchicalVocabulary(n_words=4).fit(bad)
    with pytest.raises(ValueError, match="Expected 2D array, got 1D array"):
        HierarchicalVocabulary(n_words=4).fit(np.zeros(5))
    with pytest.raises(ValueError, match="empty"):
        HierarchicalVocabulary(n_words=4).fit([])


def test_fit_transform_gives_the_training_words_and_the_model_keeps_none():
    X = _blobs(seed=4)
    voc = HierarchicalVocabulary(n_words=27, depth=3, random_state=0)
    words = voc.fit_transform(X)
    np.testing.assert_array_equal(words, voc.predict(X))
    np.testing.assert_array_equal(np.bincount(words, minlength=voc.n_words_), voc.word_counts_)
    # training-time state does not travel with the model
    assert not any(isinstance(v, np.ndarray) and len(v) == len(X) for v in vars(voc).values())


@pytest.mark.parametrize("n_jobs", [None, 2])
def test_predict_rejects_nan_without_a_separate_pass(n_jobs):
    voc = HierarchicalVocabulary(n_words=16, depth=2, random_state=0, n_jobs=n_jobs).fit(_blobs())
    X = _blobs(n=20000, seed=9)
    X[17, 3] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf descriptors \(1 of 20000\)"):
        voc.predict(X)
    X[17, 3] = 0.0
    np.testing.assert_array_equal(voc.predict(X), HierarchicalVocabulary(
        n_words=16, depth=2, random_state=0).fit(_blobs()).predict(X))


@parametrize_with_checks([HierarchicalVocabulary(n_words=16, depth=2, random_state=0)])
def test_scikit_learn_estimator_checks(estimator, check):
    """scikit-learn's whole estimator suite. Tags, each honest: two_d_array (descriptors as
    KMeans takes them); transformer_tags.preserves_dtype is empty, because transform gives
    word indices (int32), not features in the input's dtype."""
    check(estimator)


def test_n_iter_is_the_most_lloyd_iterations_of_a_node():
    X = _blobs()
    one = HierarchicalVocabulary(n_words=16, depth=2, max_iter=1, random_state=0).fit(X)
    many = HierarchicalVocabulary(n_words=16, depth=2, max_iter=50, random_state=0).fit(X)
    assert one.n_iter_ == 1 and 1 < many.n_iter_ <= 50


def test_max_samples_at_or_above_the_data_changes_nothing():
    X = _blobs(seed=5)
    ref = HierarchicalVocabulary(n_words=81, max_samples=None, random_state=0).fit(X)
    for cap in (len(X), len(X) + 1, 10**6):
        voc = HierarchicalVocabulary(n_words=81, max_samples=cap, random_state=0).fit(X)
        assert voc.n_samples_fit_ == len(X)
        np.testing.assert_array_equal(voc.node_centers_, ref.node_centers_)
        np.testing.assert_array_equal(voc.word_counts_, ref.word_counts_)


def test_max_samples_builds_the_tree_from_a_sample_and_words_every_descriptor(capsys):
    X = _blobs(seed=6)
    cap = len(X) // 4
    voc = HierarchicalVocabulary(n_words=81, max_samples=cap, random_state=0, verbose=1)
    words = voc.fit_transform(X)
    assert f"{cap:,} descriptors of {len(X):,}, max_samples={cap:,}" in capsys.readouterr().err
    assert voc.n_samples_fit_ == cap
    full = HierarchicalVocabulary(n_words=81, max_samples=None, random_state=0).fit(X)
    assert not np.array_equal(voc.node_centers_, full.node_centers_)  # another training set
    # every descriptor has its word and is counted, not only the sample
    np.testing.assert_array_equal(words, voc.predict(X))
    assert voc.word_counts_.sum() == len(X)
    np.testing.assert_array_equal(np.bincount(words, minlength=voc.n_words_), voc.word_counts_)
    # the sample is a deterministic function of random_state, and of nothing else
    again = HierarchicalVocabulary(n_words=81, max_samples=cap, random_state=0, n_jobs=2).fit(X)
    np.testing.assert_array_equal(again.node_centers_, voc.node_centers_)
    other = HierarchicalVocabulary(n_words=81, max_samples=cap, random_state=1).fit(X)
    assert not np.array_equal(other.node_centers_, voc.node_centers_)
    # the root's centre is the mean of the training sample, not of every descriptor
    assert not np.allclose(voc.node_centers_[0], X.mean(axis=0), rtol=0, atol=1e-6)
    np.testing.assert_allclose(full.node_centers_[0], X.mean(axis=0), rtol=0, atol=1e-5)


def test_max_samples_above_the_cap_is_the_same_for_every_n_jobs(small_route):
    from spacp import AppearanceChangePredictor

    def fit(n_jobs):
        acp = AppearanceChangePredictor(random_state=0, n_jobs=n_jobs).set_params(
            segmenter__n_segments=60, vocabulary__n_words=16, vocabulary__max_samples=300)
        return acp.fit(small_route["summer"][:12], small_route["winter"][:12])

    a, b = fit(1), fit(2)
    assert a.vocabulary_source_.n_samples_fit_ == 300
    assert a.vocabulary_source_.word_counts_.sum() > 300  # every superpixel has its word
    for va, vb in ((a.vocabulary_source_, b.vocabulary_source_),
                   (a.vocabulary_target_, b.vocabulary_target_)):
        np.testing.assert_array_equal(va.node_centers_, vb.node_centers_)
        np.testing.assert_array_equal(va.word_patches_, vb.word_patches_)
    assert (a.dictionary_.counts_ != b.dictionary_.counts_).nnz == 0


def test_values_too_large_for_float32_distances_are_refused_in_fit_and_predict():
    X = np.random.default_rng(0).random((300, 6)).astype(np.float32)
    big = X.copy()
    big[7, 2] = 1e30  # finite, but its square overflows float32
    with pytest.raises(ValueError, match=r"values up to 1e\+30.*rescale"):
        HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(big)
    voc = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(X)
    with pytest.raises(ValueError, match=r"values up to 1e\+30.*rescale"):
        voc.predict(big)
    nan = X.copy()
    nan[3, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf descriptors \(1 of 300\)"):
        voc.predict(nan)
    assert voc.predict(X * 1e6).shape == (300,)  # large but safe: words, no error


def test_rows_are_permuted_in_place_as_fancy_indexing_would():
    from spacp._kmeans import permute_rows

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7, 300):
        D = rng.random((n, 5)).astype(np.float32)
        for order in (np.arange(n), np.arange(n)[::-1].copy(), rng.permutation(n),
                      np.roll(np.arange(n), 1)):
            out = D.copy()
            permute_rows(out, order)
            np.testing.assert_array_equal(out, D[order])


def _words_by_counting(n, ratio, depth):
    """The words ``n_words="auto"`` makes of n descriptors: the largest b ** depth (b at
    least 2) with b ** depth * ratio descriptors within n, at most 10,000, by trying
    every b."""
    b = 2
    while (b + 1) ** depth * ratio <= n:
        b += 1
    return min(10000, b ** depth)


@pytest.mark.parametrize("n, ratio, depth", [
    (3000, 90, 2),    # 33 descriptors a word: 5 ** 2 = 25 words
    (3000, 30, 2),    # 10 ** 2 = 100
    (3000, 1000, 2),  # fewer than 2 ** depth * ratio descriptors: 2 ** 2 = 4
    (3000, 11.5, 3),  # 6 ** 3 = 216 (7 ** 3 * 11.5 = 3944 > 3000)
    (3000, 0.25, 2),  # 109 ** 2 = 11881 would be more than 10,000: 10,000
])
def test_auto_words_build_the_tree_of_the_words_the_descriptors_hold(n, ratio, depth):
    X = _blobs(n=n, k=60)
    words = _words_by_counting(n, ratio, depth)
    voc = HierarchicalVocabulary(n_words="auto", depth=depth, descriptors_per_word=ratio,
                                 random_state=0).fit(X)
    fixed = HierarchicalVocabulary(n_words=words, depth=depth, random_state=0).fit(X)
    assert voc.n_words_ == fixed.n_words_ <= words
    np.testing.assert_array_equal(voc.node_centers_, fixed.node_centers_)
    np.testing.assert_array_equal(voc.predict(X), fixed.predict(X))
    assert voc.n_words == "auto" and voc.descriptors_per_word == ratio  # parameters kept


def test_auto_words_count_every_descriptor_offered_not_the_sample():
    X = _blobs(n=3000, k=60)
    # 3000 descriptors at 30 a word: 100 words, though the tree is built from 500
    voc = HierarchicalVocabulary(n_words="auto", depth=2, descriptors_per_word=30,
                                 max_samples=500, random_state=0).fit(X)
    assert voc.n_samples_fit_ == 500 and voc.branching_ == 10


def test_descriptors_per_word_is_unused_by_a_number_of_words():
    X = _blobs(n=3000, k=60)
    a = HierarchicalVocabulary(n_words=16, depth=2, random_state=0).fit(X)
    b = HierarchicalVocabulary(n_words=16, depth=2, descriptors_per_word=1e6,
                               random_state=0).fit(X)
    np.testing.assert_array_equal(a.node_centers_, b.node_centers_)


@pytest.mark.parametrize("param, bad", [
    ("descriptors_per_word", 0), ("descriptors_per_word", -1.0),
    ("descriptors_per_word", float("nan")), ("descriptors_per_word", float("inf")),
    ("descriptors_per_word", True), ("descriptors_per_word", "90"),
    ("descriptors_per_word", None), ("n_words", "Auto"), ("n_words", 0)])
def test_auto_words_parameters_are_checked(param, bad):
    from sklearn.utils._param_validation import InvalidParameterError

    with pytest.raises(InvalidParameterError, match=f"'{param}' parameter"):
        HierarchicalVocabulary(**{"n_words": "auto", param: bad}).fit(_blobs(n=200))


@pytest.mark.parametrize("depth", [np.int64(64), np.int64(63), np.int32(32), np.int32(31),
                                   np.int64(40)])
def test_auto_words_of_a_numpy_depth_do_not_overflow(depth):
    # b ** depth in numpy integers wrapped: 2 ** 64 as int64 is 0 (one word made), and
    # 2 ** 63 a negative count; the words are those of the same depth as a Python int
    X = _blobs(n=300)
    voc = HierarchicalVocabulary(n_words="auto", depth=depth, random_state=0)
    assert voc._words_for(300) == 10000 == _words_by_counting(300, 90, int(depth))
    assert voc.fit(X).n_words_ == HierarchicalVocabulary(
        n_words="auto", depth=int(depth), random_state=0).fit(X).n_words_ > 1


@pytest.mark.parametrize("ratio", [5e-324, 1e-310])
def test_auto_words_of_a_ratio_too_small_for_a_float_quotient(ratio):
    # 3000 / 5e-324 is inf: the floor of its root failed (OverflowError: cannot convert
    # float infinity to integer); any ratio that small asks the most words
    X = _blobs(n=3000)
    for depth in (1, 2, 4, 13):
        voc = HierarchicalVocabulary(n_words="auto", depth=depth, descriptors_per_word=ratio,
                                     random_state=0)
        assert voc._words_for(3000) == 10000, depth
    assert voc.fit(X).n_words_ > 1


def test_a_pickle_from_before_descriptors_per_word_loads_with_it(tmp_path):
    # failed before: a vocabulary pickled before the parameter (spacp 0.1's pickles, read
    # with trust_pickle=True and by spacp convert) unpickled without it, and get_params,
    # repr, clone and spacp.convert raised AttributeError: 'HierarchicalVocabulary' object
    # has no attribute 'descriptors_per_word'
    import pickle

    import joblib
    from sklearn.base import clone

    import spacp
    from spacp.persistence import _FORMAT, convert

    X = _blobs(n=500)
    voc = HierarchicalVocabulary(n_words=16, depth=2, random_state=0).fit(X)
    del voc.descriptors_per_word  # the state of a vocabulary pickled before it existed
    old = pickle.loads(pickle.dumps(voc))
    assert old.descriptors_per_word == 90.0
    assert "descriptors_per_word" not in repr(old)  # the default: repr leaves it out
    assert clone(old).get_params() == HierarchicalVocabulary(n_words=16, depth=2,
                                                             random_state=0).get_params()
    np.testing.assert_array_equal(old.predict(X), voc.predict(X))
    path = tmp_path / "old.pkl"
    joblib.dump({"format": _FORMAT, "spacp_version": spacp.__version__, "model": voc}, path)
    new = convert(path, tmp_path / "new.spacp", trust_pickle=True)
    assert spacp.load(new).descriptors_per_word == 90.0
