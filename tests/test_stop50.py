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
    for trial in range(200):
        n_q, n_db = int(rng.integers(1, 20)), int(rng.integers(1, 50))
        qp = (rng.uniform(-10, 60, n_q) if trial % 2
              else rng.integers(-8, 58, n_q).astype(float))
        tol = float(rng.choice([0, 0.5, 1, 2.5, 5, 100]))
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
