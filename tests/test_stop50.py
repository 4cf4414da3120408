"""Reliability of stop 50: the places of the queries beside a database of 10**12 frames."""

import numpy as np
import pytest

from spacp import _ground_truth as gtmod
from spacp.metrics import GroundTruth, precision_recall


@pytest.mark.parametrize("soft", [None, 0.0, 2.5])
def test_placed_queries_beside_an_aligned_database_match_from_places(soft):
    """The query places with the database's left to 0..n-1 place only the database frames
    a query can reach; the pairs are from_places' over every frame (a slow reference)."""
    rng = np.random.default_rng(0)
    for trial in range(400):
        n_q, n_db = int(rng.integers(1, 20)), int(rng.integers(1, 50))
        qp = [rng.uniform(-10, 60, n_q), rng.integers(-8, 58, n_q).astype(float),
              rng.uniform(-1e18, 1e18, n_q), rng.choice([-1e16, 1e16, 0.5, 3], n_q)][trial % 4]
        tol = float(rng.choice([0, 1e-12, 0.5, 1, 2.5, 5, 100, 1e16, 1e18]))
        s = None if soft is None else tol + soft
        got = gtmod.resolve(n_q, n_db, tolerance=tol, soft_tolerance=s, query_places=qp)
        want = GroundTruth.from_places(qp, np.arange(n_db), tol, soft_tolerance=s)
        assert got.shape == want.shape
        np.testing.assert_array_equal(got.to_matrix(), want.to_matrix())
        np.testing.assert_array_equal(got.to_matrix(soft=True), want.to_matrix(soft=True))


def test_precision_recall_with_query_places_and_a_huge_database():
    """precision_recall(..., query_places=..., n_database=10**12) made np.arange(10**12)
    (7.3 TiB) for the database's places; at either end of the database the curve is the
    one of the same places in a small database."""
    scores = np.linspace(1, 0, 40)
    small = precision_recall(scores, np.arange(40)[::-1] + 3, tolerance=1,
                             query_places=np.arange(40) + 3, n_database=50)
    assert small.recall.max() == pytest.approx(2 / 40)  # queries 19 and 20 are right
    for start in (3, 10**12 - 45):
        places = np.arange(40) + start
        c = precision_recall(scores, places[::-1].copy(), tolerance=1, query_places=places,
                             n_database=10**12)
        np.testing.assert_array_equal(c.precision, small.precision)
        np.testing.assert_array_equal(c.recall, small.recall)
        gt = gtmod.resolve(40, 10**12, tolerance=1, query_places=places)
        assert gt.n_hard == 40 * 3 and gt.positives(0).tolist() == [start - 1, start, start + 1]


def test_still_frames_refuses_a_thumbnail_past_the_pixel_limit():
    """still_frames' size made thumbnails of any size (size=(100000, 100000): 10 GB a
    frame); it is held to the pixel limit as SeqSLAM's image_size is, and checked by the
    one size check."""
    from spacp.datasets import still_frames

    frames = [np.zeros((32, 64), np.uint8)] * 3
    with pytest.raises(ValueError, match=r"size=\(100000, 100000\) is 100000x100000 pixels"):
        still_frames(frames, size=(100000, 100000))
    with pytest.raises(ValueError, match=r"size must be \(height, width\), two positive"):
        still_frames(frames, size=(32, True))
    assert still_frames(frames, size=(8, 16)).tolist() == [False, True, True]


def test_query_places_far_apart_place_only_their_own_windows():
    """Two queries at either end of a database of 10**12 frames placed every frame between
    them (the first fix placed the span from the lowest to the highest query)."""
    for n in (200_000_000, 10**12):
        gt = gtmod.resolve(2, n, tolerance=0, query_places=[0, n - 1])
        assert gt.positives(0).tolist() == [0] and gt.positives(1).tolist() == [n - 1]
        c = precision_recall(np.array([0.9, 0.8]), np.array([0, n - 1]), tolerance=0,
                             query_places=[0, n - 1], n_database=n)
        assert c.recall.max() == 1.0


def test_huge_places_pair_as_from_places_pairs_them():
    """At places and tolerances of 1e18 the float64 differences round; both forms of the
    same ground truth agree on which pairs that makes."""
    from spacp.metrics import recall_at_k

    S = np.array([[0.0, 0, 0, 0, 0, 0, 1]])
    assert recall_at_k(S, k=1, query_places=[-1e18], tolerance=1e18) == recall_at_k(
        S, k=1, query_places=[-1e18], database_places=np.arange(7), tolerance=1e18) == 1.0


def test_queries_without_a_second_best_are_not_matched():
    """A database a few starts longer than the match window: the queries whose best start
    has every other scoring start within the window scored ratio 0 (-0.0, the most
    confident score) silently; they are no match now, with a warning, batch and online,
    and the others keep their scores."""
    import warnings

    from spacp.datasets import make_route
    from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM

    r = make_route(n_frames=14, image_size=(60, 107), conditions=("summer", "winter"),
                   random_state=0)
    m = SeqSLAM(ds=4, match_window=10).fit(r["summer"])
    with pytest.warns(UserWarning, match=r"2 queries have no second best: .* use "
                      r"match_window < 10 \(a second best for every query\)"):
        got = m.predict(r["winter"])
    assert got.index[6] == got.index[7] == -1 and np.isnan(got.score[6:8]).all()
    assert (got.score[np.isfinite(got.score)] < 0).all()  # no ratio-0 match is left
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # below the bound every query has a second best
        wide = SeqSLAM(ds=4, match_window=9).fit(r["summer"]).predict(r["winter"])
    assert (wide.index[2:12] >= 0).all()
    o = OnlineSeqSLAM(ds=4, match_window=10).fit(r["summer"])
    with pytest.warns(UserWarning, match=r"query 6 has no second best.*said once a stream"):
        res = o.update_many(r["winter"])
    assert res.index[6] == res.index[7] == -1 and (res.score[np.isfinite(res.score)] < 0).all()
