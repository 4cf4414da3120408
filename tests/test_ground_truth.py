"""Ground truth in every form (issue 25) and the metrics' edge cases (issue 21, item 11):
each form against a slow obvious reference, and against VPR_Tutorial's createPR and
recallAtK re-derived here (its matrices are (database, query): transposed below)."""

import math
import warnings

import numpy as np
import pytest

from spacp.metrics import (
    GroundTruth,
    PlaceRecognitionScorer,
    TiedSimilarityWarning,
    average_precision,
    max_f_score,
    precision_recall,
    recall_at_k,
    recall_at_precision,
)

# -- slow references -------------------------------------------------------------------


def ref_aligned(n_q, n_db, tol):
    return np.array([[abs(i - j) <= tol for j in range(n_db)] for i in range(n_q)])


def ref_positions(q, d, radius):
    return np.array([[math.dist(a, b) <= radius for b in d] for a in q])


def ref_haversine(q, d, radius, R=6_371_008.8):
    def dist(a, b):
        p1, p2 = math.radians(a[0]), math.radians(b[0])
        h = (math.sin((p2 - p1) / 2) ** 2
             + math.cos(p1) * math.cos(p2) * math.sin(math.radians(b[1] - a[1]) / 2) ** 2)
        return 2 * R * math.asin(math.sqrt(h))
    return np.array([[dist(a, b) <= radius for b in d] for a in q])


def ref_single(S, hard, soft=None):
    """Single best match, pessimistic ties, soft-only pairs no candidates: (P, R) per
    distinct best score, best first."""
    n_q, n_db = S.shape
    ignore = np.zeros_like(hard) if soft is None else soft & ~hard
    decisions = []
    for i in range(n_q):
        cand = [(S[i, j], j) for j in range(n_db) if not np.isnan(S[i, j]) and not ignore[i, j]]
        if not cand:
            continue
        best = max(v for v, _ in cand)
        decisions.append((best, all(hard[i, j] for v, j in cand if v == best)))
    gtp = sum(hard[i].any() for i in range(n_q))
    P, R = [1.0], [0.0]
    for t in sorted({v for v, _ in decisions}, reverse=True):
        tp = sum(ok for v, ok in decisions if v >= t)
        fp = sum(not ok for v, ok in decisions if v >= t)
        P.append(tp / (tp + fp))
        R.append(tp / gtp if gtp else 0.0)
    return np.array(P), np.array(R)


def ref_recall_at_k(S, hard, k, soft=None):
    n_q, n_db = S.shape
    ignore = np.zeros_like(hard) if soft is None else soft & ~hard
    hits = total = 0
    for i in range(n_q):
        if not hard[i].any():
            continue
        total += 1
        true = [S[i, j] for j in range(n_db) if hard[i, j] and not np.isnan(S[i, j])]
        if not true:
            continue
        wrong_above = sum(1 for j in range(n_db) if not hard[i, j] and not ignore[i, j]
                          and not np.isnan(S[i, j]) and S[i, j] >= max(true))
        hits += wrong_above < k
    return hits / max(total, 1)


# -- VPR_Tutorial's evaluation (evaluation/metrics.py), re-derived ---------------------


def vpr_tutorial_create_pr(S_in, GThard, GTsoft=None, matching="multi", n_thresh=100,
                           thresholds=None):
    """createPR: S, GT are (n_database, n_query); soft-only similarities lowered to the
    minimum; linearly spaced thresholds from max to min (or the ones given)."""
    GT = GThard.astype(bool)
    S = S_in.copy()
    if GTsoft is not None:
        S[GTsoft.astype(bool) & ~GT] = S.min()
    if matching == "single":
        GTP = np.count_nonzero(GT.any(0))
        GT = GT[np.argmax(S, axis=0), np.arange(GT.shape[1])]
        S = np.max(S, axis=0)
    else:
        GTP = np.count_nonzero(GT)
    P, R, T = [1.0], [0.0], [np.inf]
    for t in (np.linspace(S.max(), S.min(), n_thresh) if thresholds is None else thresholds):
        B = S >= t
        TP, FP = np.count_nonzero(GT & B), np.count_nonzero(~GT & B)
        P.append(TP / (TP + FP))
        R.append(TP / GTP)
        T.append(t)
    return np.array(P), np.array(R), np.array(T)


def vpr_tutorial_recall_at_k(S_in, GThard, GTsoft, K):
    GT, soft = GThard.astype(bool), GTsoft.astype(bool)
    S = S_in.copy()
    S[soft & ~GT] = S.min()
    j = GT.sum(0) > 0
    S, GT = S[:, j], GT[:, j]
    i = S.argsort(0)[-K:, :]
    jj = np.tile(np.arange(i.shape[1]), [K, 1])
    return np.sum(GT[i, jj].sum(0) > 0) / GT.shape[1]


def curve_at(curve, t):
    """spacp's (P, R) at threshold t: its last point whose threshold is >= t."""
    i = np.flatnonzero(curve.thresholds >= t)[-1]
    return curve.precision[i], curve.recall[i]


def _random_problem(seed, n_q=14, n_db=17):
    rng = np.random.default_rng(seed)
    S = rng.random((n_q, n_db))
    hard = rng.random((n_q, n_db)) < 0.12
    hard[rng.integers(n_q)] = False  # a query without a true match
    soft = hard | (rng.random((n_q, n_db)) < 0.15)
    return S, hard, soft


# -- every form against the references ---------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_matrix_and_soft_against_the_slow_reference(seed):
    S, hard, soft = _random_problem(seed)
    S[0, 3] = np.nan
    S[2, :5] = S[2].max() + 1  # a tie at the best: pessimistic
    before = S.copy()
    for sft in (None, soft):
        c = precision_recall(S, ground_truth=hard, ground_truth_soft=sft)
        P, R = ref_single(S, hard, sft)
        np.testing.assert_allclose(c.precision, P)
        np.testing.assert_allclose(c.recall, R)
        lists = [np.flatnonzero(row).tolist() for row in hard]
        soft_lists = None if sft is None else [np.flatnonzero(row) for row in sft]
        c2 = precision_recall(S, ground_truth=lists, ground_truth_soft=soft_lists)
        np.testing.assert_array_equal(c2.precision, c.precision)
        for k in (1, 2, 5):
            assert recall_at_k(S, k, ground_truth=hard, ground_truth_soft=sft) == \
                pytest.approx(ref_recall_at_k(S, hard, k, sft))
    np.testing.assert_array_equal(S, before)  # nothing the user passed is modified


@pytest.mark.parametrize("seed", range(3))
def test_against_vpr_tutorials_formulas(seed):
    S, hard, soft = _random_problem(seed + 10)
    # VPR_Tutorial lowers soft-only pairs to min(S): keep the minimum a plain wrong pair, so
    # that only its last threshold (where it counts them as false positives) differs
    S[~soft] += 1.0
    S[np.unravel_index(np.argmin(np.where(soft, np.inf, S)), S.shape)] = -1.0
    for matching in ("single", "multi"):
        P, R, T = vpr_tutorial_create_pr(S.T, hard.T, soft.T, matching)
        c = precision_recall(S, protocol=matching, ground_truth=hard, ground_truth_soft=soft)
        for p, r, t in zip(P[1:-1], R[1:-1], T[1:-1]):
            assert curve_at(c, t) == pytest.approx((p, r))
        # without soft positives every threshold agrees, the last one included
        P, R, T = vpr_tutorial_create_pr(S.T, hard.T, None, matching)
        c = precision_recall(S, protocol=matching, ground_truth=hard)
        for p, r, t in zip(P[1:], R[1:], T[1:]):
            assert curve_at(c, t) == pytest.approx((p, r))
    for k in (1, 3, 5):
        assert recall_at_k(S, k, ground_truth=hard, ground_truth_soft=soft) == \
            pytest.approx(vpr_tutorial_recall_at_k(S.T, hard.T, soft.T, k))
    # recallAt100precision (the largest recall where P == 1), with every distinct score as
    # a threshold (spacp's exact sweep): equal
    for matching in ("single", "multi"):
        c = precision_recall(S, protocol=matching, ground_truth=hard)
        P, R, _ = vpr_tutorial_create_pr(S.T, hard.T, None, matching,
                                         thresholds=c.thresholds[1:])
        assert recall_at_precision(c) == pytest.approx(R[P == 1].max())
        assert recall_at_precision(S, protocol=matching, ground_truth=hard) == \
            recall_at_precision(c)
        assert max_f_score(S, protocol=matching, ground_truth=hard) == c.max_f_score()
        assert average_precision(S, protocol=matching, ground_truth=hard) == \
            average_precision(c)
    with pytest.raises(ValueError, match="the curve is given"):
        max_f_score(c, ground_truth=hard)


def _aligned_forms(n, tol=5):
    """Aligned +-tol written in every form."""
    matrix = ref_aligned(n, n, tol)
    lists = [np.flatnonzero(r).tolist() for r in matrix]
    xy = np.c_[np.arange(n) * 10.0, np.zeros(n)]             # 10 m apart
    xyz = np.c_[np.zeros(n), np.arange(n) * 3.0, np.full(n, 7.0)]
    step = 0.0001                                              # degrees of latitude
    latlon = np.c_[55 + np.arange(n) * step, np.full(n, 13.0)]
    metres = 6_371_008.8 * math.radians(step)
    return {
        "aligned": GroundTruth.aligned(n, tolerance=tol),
        "matrix": matrix, "lists": lists,
        "xy": GroundTruth.from_positions(xy, xy, radius=10 * tol + 5),
        "xyz": GroundTruth.from_positions(xyz, xyz, radius=3 * tol + 1),
        "latlon": GroundTruth.from_positions(latlon, latlon, radius=metres * (tol + 0.5),
                                             metric="haversine"),
        "places": GroundTruth.from_places(np.arange(n) * 2.0, np.arange(n) * 2.0, 2 * tol),
    }


def test_aligned_written_as_matrix_lists_and_positions_give_identical_curves():
    n = 40
    rng = np.random.default_rng(3)
    S = rng.random((n, n)) + 2 * np.eye(n) * (rng.random(n) < 0.6)[:, None]
    score, index = S.max(1), S.argmax(1)
    score[:3] = np.nan
    legacy = precision_recall(S)
    legacy_index = precision_recall(score, index, n_database=n)
    legacy_rk = recall_at_k(S, (1, 5, 10))
    np.testing.assert_array_equal(GroundTruth.aligned(n).to_matrix(), ref_aligned(n, n, 5))
    for name, gt in _aligned_forms(n).items():
        c = precision_recall(S, ground_truth=gt)
        np.testing.assert_array_equal(c.precision, legacy.precision, err_msg=name)
        np.testing.assert_array_equal(c.recall, legacy.recall, err_msg=name)
        ci = precision_recall(score, index, ground_truth=gt, n_database=n)
        np.testing.assert_array_equal(ci.precision, legacy_index.precision, err_msg=name)
        np.testing.assert_array_equal(ci.recall, legacy_index.recall, err_msg=name)
        assert recall_at_k(S, (1, 5, 10), ground_truth=gt) == legacy_rk, name
        assert average_precision(c) == average_precision(legacy)
    # and the legacy form itself equals the slow reference
    P, R = ref_single(S, ref_aligned(n, n, 5))
    np.testing.assert_allclose(legacy.precision, P)
    np.testing.assert_allclose(legacy.recall, R)


class _Identity:
    """A predictor that predicts its input: the scorer's matching without a model."""

    def predict(self, X):
        return list(X)


def test_the_scorer_takes_every_form():
    from spacp.place_recognition import BriefGist

    rng = np.random.default_rng(0)
    base = [rng.integers(0, 256, (40, 40, 3), dtype=np.uint8) for _ in range(12)]
    X = [np.clip(f.astype(int) + rng.integers(-40, 40, f.shape), 0, 255).astype(np.uint8)
         for f in base]
    forms = _aligned_forms(12, tol=1)
    for metric in ("max_f", "recall_at_1", "average_precision"):
        for way in ("database", "queries"):
            legacy = PlaceRecognitionScorer(BriefGist(), tolerance=1, metric=metric,
                                            translate=way)(_Identity(), X, base)
            for name, gt in forms.items():
                got = PlaceRecognitionScorer(BriefGist(), metric=metric, translate=way,
                                             ground_truth=gt)(_Identity(), X, base)
                assert got == legacy, (metric, way, name)
    # a ground truth that puts every place elsewhere scores nothing
    shifted = [[(i + 6) % 12] for i in range(12)]
    assert PlaceRecognitionScorer(BriefGist(), metric="recall_at_1", ground_truth=shifted)(
        _Identity(), X, base) < PlaceRecognitionScorer(BriefGist(), tolerance=0,
                                                       metric="recall_at_1")(
        _Identity(), X, base)


def test_positions_against_loops():
    rng = np.random.default_rng(0)
    q, d = rng.uniform(0, 100, (30, 2)), rng.uniform(0, 100, (40, 2))
    np.testing.assert_array_equal(GroundTruth.from_positions(q, d, 15).to_matrix(),
                                  ref_positions(q, d, 15))
    q3, d3 = rng.uniform(0, 50, (20, 3)), rng.uniform(0, 50, (25, 3))
    np.testing.assert_array_equal(GroundTruth.from_positions(q3, d3, 12).to_matrix(),
                                  ref_positions(q3, d3, 12))
    ql = np.c_[rng.uniform(40.43, 40.46, 30), rng.uniform(-80.02, -79.98, 30)]  # Pittsburgh
    dl = np.c_[rng.uniform(40.43, 40.46, 50), rng.uniform(-80.02, -79.98, 50)]
    gt = GroundTruth.from_positions(ql, dl, 25 * 20, soft_radius=25 * 40, metric="haversine")
    np.testing.assert_array_equal(gt.to_matrix(), ref_haversine(ql, dl, 500))
    np.testing.assert_array_equal(gt.to_matrix(soft=True),
                                  ref_haversine(ql, dl, 1000) & ~ref_haversine(ql, dl, 500))
    # 1-D, with duplicates and a zero radius
    p = np.array([0.0, 1.0, 1.0, 3.5])
    np.testing.assert_array_equal(GroundTruth.from_positions(p, p, 0).to_matrix(),
                                  p[:, None] == p[None, :])


def test_the_aligned_form_stays_sparse_for_a_long_ride():
    gt = GroundTruth.aligned(200_000, tolerance=5)  # a dense matrix would be 40 GB
    assert gt.n_hard == 200_000 * 11 - 2 * (5 + 4 + 3 + 2 + 1)
    assert gt.positives(100).tolist() == list(range(95, 106))


def test_soft_only_candidates_are_neither_right_nor_wrong():
    # query 0's own candidate is soft only: left out, the query still counts in the recall
    hard = np.array([[True, False, False], [False, True, False]])
    soft = np.array([[True, True, False], [False, True, False]])
    c = precision_recall(np.array([0.9, 0.8]), np.array([1, 1]), ground_truth=hard,
                         ground_truth_soft=soft)
    assert c.precision.tolist() == [1.0, 1.0] and c.recall.tolist() == [0.0, 0.5]
    # from the matrix: the soft-only best is no candidate, the next best (right) is taken
    S = np.array([[0.5, 0.9, 0.1], [0.0, 0.8, 0.1]])
    assert precision_recall(S, ground_truth=hard, ground_truth_soft=soft).recall[-1] == 1.0
    assert precision_recall(S, ground_truth=hard).recall[-1] == 0.5


@pytest.mark.parametrize("call, match", [
    (lambda: precision_recall(np.eye(3), ground_truth=np.eye(4, dtype=bool)),
     r"describes \(4, 4\).*\(3, 3\)"),
    (lambda: precision_recall(np.eye(3), ground_truth=[[0], [5], [2]]),
     r"ground_truth\[1\] holds the database index 5, outside 0..2"),
    (lambda: precision_recall(np.eye(3), ground_truth=np.eye(3) * 2),
     "must hold booleans"),
    (lambda: precision_recall(np.eye(3), ground_truth=[[0], [1], [2]], query_places=[0, 1, 2]),
     "not both"),
    (lambda: precision_recall(np.ones(3), np.arange(3), ground_truth=[[0], [1], [2]]),
     "give n_database"),
    (lambda: precision_recall(np.eye(3), ground_truth_soft=np.eye(3, dtype=bool)),
     "needs ground_truth"),
    (lambda: precision_recall(np.eye(3), ground_truth=[[0], ["a"], [2]]),
     r"ground_truth\[1\] must be a list of integer database indices"),
    (lambda: GroundTruth.from_positions([[0, 0]], [[0, 0, 0]], 5), "2 coordinates"),
    (lambda: GroundTruth.from_positions([[95.0, 0]], [[0, 0]], 5, metric="haversine"),
     "latitude outside"),
    (lambda: GroundTruth.from_positions([[0, 0]], [[0, 0]], -1), "radius must be"),
    (lambda: GroundTruth.from_positions([[0, 0]], [[0, 0]], 5, soft_radius=1), "smaller"),
])
def test_bad_ground_truth_is_named(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# -- issue 21, item 11 -------------------------------------------------------------------


def test_index_form_does_not_guess_the_database_size():
    # 4 queries along places 0..3, a database of 2 frames (places 0, 1), tolerance 0:
    # queries 0 and 1 are found, 2 and 3 have no true match: recall 1.0, not 0.5
    scores, index = np.array([0.9, 0.8, np.nan, np.nan]), np.array([0, 1, -1, -1])
    with pytest.raises(ValueError, match="database's size is unknown"):
        precision_recall(scores, index, tolerance=0)
    assert precision_recall(scores, index, tolerance=0, n_database=2).recall[-1] == 1.0
    with pytest.raises(ValueError, match="outside the database"):
        precision_recall(np.array([0.9]), np.array([2]), n_database=2)


def test_recall_at_k_refuses_a_float_k():
    for k in (1.0, "1", None, [1, 2.0]):
        with pytest.raises(ValueError, match="k must be a positive integer"):
            recall_at_k(np.eye(3), k=k)


def test_string_places_are_refused_clearly():
    with pytest.raises(ValueError, match="query_places must be numbers.*strings"):
        precision_recall(np.eye(3), query_places=["a", "b", "c"])
    with pytest.raises(ValueError, match="database_places must be numbers"):
        recall_at_k(np.eye(3), database_places="abc")


def test_constant_similarities_get_no_credit_from_where_the_truth_lies():
    S = np.zeros((20, 20))
    with pytest.warns(TiedSimilarityWarning, match="20 of 20 queries"):
        r = recall_at_k(S, (1, 10))
    assert r[1] == 0.0  # was 0.15: every tie went to database frame 0
    assert r == {k: ref_recall_at_k(S, ref_aligned(20, 20, 5), k) for k in (1, 10)}
    with pytest.warns(TiedSimilarityWarning):
        assert precision_recall(S).max_f_score() == 0.0


def test_matchers_warn_when_a_querys_similarities_are_all_equal():
    from spacp.place_recognition import BriefGist

    black = [np.zeros((60, 60, 3), np.uint8)] * 12
    m = BriefGist().fit(black)
    with pytest.warns(TiedSimilarityWarning, match="12 of 12 queries"):
        m.predict(black)
    with pytest.warns(TiedSimilarityWarning):
        assert precision_recall(m.decision_function(black)).max_f_score() == 0.0
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (60, 60, 3), dtype=np.uint8) for _ in range(5)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", TiedSimilarityWarning)
        BriefGist().fit(frames).predict(frames)  # distinct frames: no warning


def test_still_frames_of_an_iterator_or_a_mapping():
    from spacp.datasets import still_frames

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (32, 64), dtype=np.uint8) for _ in range(3)]
    frames.insert(2, frames[1].copy())
    expected = still_frames(frames).tolist()
    assert expected == [False, False, True, False]
    assert still_frames(iter(frames)).tolist() == expected
    assert still_frames(f for f in frames).tolist() == expected
    other = [f.copy() for f in frames]
    other[1] = other[0].copy()  # still in the second condition only
    assert still_frames({"summer": frames, "winter": other}).tolist() == [False, True, True,
                                                                          False]
    with pytest.raises(ValueError, match="same number of frames"):
        still_frames({"summer": frames, "winter": frames[:2]})
    for bad in (5, "frames", {}):
        with pytest.raises(ValueError, match="data"):
            still_frames(bad)


def test_result_table_to_json_is_valid_json():
    import json

    from spacp.experiments import ResultTable
    from spacp.metrics import PRCurve

    c = PRCurve(np.array([1.0, np.nan]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    t = ResultTable("t", [{"max_f": float("nan"), "r": np.float32("inf"), "a": np.arange(2)}],
                    [c], info={"x": np.nan, "arr": np.array([1.5, np.nan])})

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    data = json.loads(t.to_json(), parse_constant=refuse)
    assert data["rows"] == [{"max_f": None, "r": None, "a": [0, 1]}]
    assert data["curves"][0]["precision"] == [1.0, None]
    assert data["info"] == {"x": None, "arr": [1.5, None]}


def test_displays_of_odd_contents_do_not_raise():
    from spacp.experiments import ResultTable
    from spacp.metrics import PRCurve
    from spacp.place_recognition import Matches

    c = PRCurve(np.array([1.0, 0.5]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    odd = ResultTable(7, [{1: None, "ds": None, "input": None, "max_f": None}], [c])
    assert "<th>1</th>" in odd._repr_html_() and "| 1 | ds |" in odd.to_markdown()
    html = ResultTable("x", [{"ds": 1}], ["not a curve"])._repr_html_()
    assert html.startswith("<div>") and html.endswith("</div>") and "(no plot: " in html
    for index, score in (([1, 2, 3], [0.5]), ([0], [0.5, 0.2, np.nan]), (None, None),
                         (4, 0.5), (["a", None], [None, "x"]), (np.arange(9), np.ones(9))):
        text = Matches(index, score)._repr_html_()
        assert text.startswith("<div><b>Matches</b>")
    assert "index has 3 entries but score 1" in Matches([1, 2, 3], [0.5])._repr_html_()
