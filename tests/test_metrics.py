import numpy as np
import pytest

from spacp.metrics import PRCurve, max_f_score, precision_recall, recall_at_precision


def test_worked_example_with_ties_and_missing_candidates():
    # 6 queries, database 0..9, tolerance 1; query 4 has no candidate
    index = np.array([0, 1, 7, 3, -1, 5])
    score = np.array([0.9, 0.8, 0.8, 0.5, np.nan, 0.1])
    c = precision_recall(score, index, tolerance=1, database_places=np.arange(10))
    # thresholds: inf | 0.9 (q0 ok) | 0.8 (q1 ok, q2 wrong: a tie, one step) | 0.5 (q3 ok) | 0.1 (q5 ok)
    np.testing.assert_allclose(c.thresholds, [np.inf, 0.9, 0.8, 0.5, 0.1])
    np.testing.assert_allclose(c.precision, [1, 1, 2 / 3, 3 / 4, 4 / 5])
    np.testing.assert_allclose(c.recall, [0, 1 / 6, 2 / 6, 3 / 6, 4 / 6])  # q4 counts too
    assert c.recall_at_precision(1.0) == pytest.approx(1 / 6)
    f = [2 * p * r / (p + r) for p, r in zip(c.precision[1:], c.recall[1:])]
    assert c.max_f_score() == pytest.approx(max(f))


def test_all_right_and_all_wrong():
    right = precision_recall(np.array([3.0, 2.0, 1.0]), np.array([0, 1, 2]), tolerance=0,
                             n_database=3)
    assert right.max_f_score() == 1.0 and right.recall_at_precision(1.0) == 1.0
    wrong = precision_recall(np.array([3.0, 2.0, 1.0]), np.array([2, 0, 0]), tolerance=0,
                             n_database=3)
    assert wrong.max_f_score() == 0.0 and wrong.recall_at_precision(1.0) == 0.0
    none = precision_recall(np.full(3, np.nan), np.full(3, -1), database_places=np.arange(3))
    assert none.max_f_score() == 0.0 and none.precision.tolist() == [1.0]


def test_similarity_matrix_single_best_match():
    S = np.array([[0.9, 0.1, 0.0],
                  [0.2, 0.3, 0.8],    # best is wrong (2 vs 1)
                  [np.nan, np.nan, np.nan],  # no candidate
                  [0.1, 0.2, 0.7]])
    c = precision_recall(S, tolerance=0, query_places=[0, 1, 2, 2], database_places=[0, 1, 2])
    np.testing.assert_allclose(c.precision, [1, 1, 1 / 2, 2 / 3])
    np.testing.assert_allclose(c.recall, [0, 1 / 4, 1 / 4, 2 / 4])


def test_multi_match_protocol_with_ignored_band():
    S = np.array([[0.9, 0.5, 0.1],
                  [0.8, 0.7, 0.6]])
    # hard truth: |i - j| == 0; band |i - j| <= 1 ignored except the diagonal
    c = precision_recall(S, tolerance=1, protocol="multi", hard_tolerance=0)
    # entries kept: (0,0) T 0.9, (0,2) F 0.1, (1,1) T 0.7; (0,1),(1,0),(1,2) ignored
    np.testing.assert_allclose(c.thresholds, [np.inf, 0.9, 0.7, 0.1])
    np.testing.assert_allclose(c.precision, [1, 1, 1, 2 / 3])
    np.testing.assert_allclose(c.recall, [0, 0.5, 1.0, 1.0])


def test_functions_and_errors():
    c = PRCurve(np.array([1.0, 0.5]), np.array([0.0, 0.5]), np.array([np.inf, 1.0]))
    assert max_f_score(c) == 0.5 and recall_at_precision(c, 0.5) == 0.5
    with pytest.raises(ValueError, match="protocol"):
        precision_recall(np.zeros((2, 2)), protocol="some")
    with pytest.raises(ValueError, match="matrix"):
        precision_recall(np.zeros(3))
    with pytest.raises(ValueError, match="multi-match"):
        precision_recall(np.zeros(3), np.zeros(3), protocol="multi")
    with pytest.raises(ValueError, match="query_places must have 2"):
        precision_recall(np.zeros((2, 2)), query_places=[1])


def test_place_recognition_scorer_in_a_grid_search():
    from sklearn.model_selection import GridSearchCV, KFold

    from spacp import AppearanceChangePredictor
    from spacp.datasets import make_route
    from spacp.metrics import PlaceRecognitionScorer
    from spacp.place_recognition import BriefGist, SeqSLAM

    route = make_route(n_frames=32, image_size=(60, 107), conditions=("summer", "winter"),
                       random_state=1)
    X, y = list(route["summer"]), list(route["winter"])
    search = GridSearchCV(
        AppearanceChangePredictor(random_state=0),
        {"segmenter__n_segments": [100], "vocabulary__n_words": [16, 81],
         "dictionary__mass": ["wta", 1.0]},
        scoring=PlaceRecognitionScorer(SeqSLAM(ds=4)), cv=KFold(n_splits=2, shuffle=False))
    search.fit(X, y)
    assert len(search.cv_results_["mean_test_score"]) == 4
    assert np.all((search.cv_results_["mean_test_score"] >= 0) & (search.cv_results_["mean_test_score"] <= 1))
    # the scorer's number is the max F of the curve it computes
    acp = search.best_estimator_
    scorer = PlaceRecognitionScorer(BriefGist(), metric="recall_at_100")
    assert scorer(acp, X[:16], y[:16]) == scorer.curve(acp, X[:16], y[:16]).recall_at_precision(1.0)
    with pytest.raises(ValueError, match="metric"):
        PlaceRecognitionScorer(SeqSLAM(), metric="auc")  # not a metric spacp knows


@pytest.fixture(scope="module")
def route_model():
    from spacp import AppearanceChangePredictor
    from spacp.datasets import make_route

    route = make_route(n_frames=40, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=2)
    X, y = list(route["summer"]), list(route["winter"])
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=60, vocabulary__n_words=16).fit(X[:20], y[:20])
    return acp, X[20:], y[20:]


def _by_hand(database, queries, ds=4, **kw):
    """Predictions fed to SeqSLAM by hand, and an independent max F (best match per query,
    +-5 frames, every query in the recall)."""
    from spacp.place_recognition import SeqSLAM

    m = SeqSLAM(ds=ds, **kw).fit(database).predict(queries)
    ok = ~np.isnan(m.score)
    correct = np.abs(m.index[ok] - np.flatnonzero(ok)) <= 5
    order = np.argsort(-m.score[ok], kind="stable")
    tp = np.cumsum(correct[order])
    p, r = tp / np.arange(1, len(tp) + 1), tp / len(queries)
    best = 0.0
    for k in range(len(tp)):  # a threshold after each distinct score
        if k + 1 < len(tp) and m.score[ok][order][k + 1] == m.score[ok][order][k]:
            continue
        if p[k] + r[k] > 0:
            best = max(best, 2 * p[k] * r[k] / (p[k] + r[k]))
    return best


@pytest.mark.parametrize("translate", ["database", "queries"])
def test_scorer_ways_equal_predictions_fed_by_hand(route_model, translate):
    from spacp.metrics import PlaceRecognitionScorer
    from spacp.place_recognition import SeqSLAM

    acp, X, y = route_model
    predicted = acp.predict(X)
    db, q = (predicted, y) if translate == "database" else (y, predicted)
    score = PlaceRecognitionScorer(SeqSLAM(ds=4), translate=translate)(acp, X, y)
    assert score == pytest.approx(_by_hand(db, q), abs=1e-12)


def test_scorer_ways_with_the_inverse_and_unknown_ways(route_model):
    from spacp.metrics import PlaceRecognitionScorer
    from spacp.place_recognition import SeqSLAM

    acp, X, y = route_model
    inv = acp.inverse()  # winter predicted into summer, as the queries
    score = PlaceRecognitionScorer(SeqSLAM(ds=4), translate="queries")(inv, y, X)
    assert score == pytest.approx(_by_hand(X, inv.predict(y)), abs=1e-12)
    with pytest.raises(ValueError, match="translate must be one of 'database', 'queries'"):
        PlaceRecognitionScorer(SeqSLAM(), translate="both")
    assert "translate='queries'" in repr(PlaceRecognitionScorer(SeqSLAM(), translate="queries"))


@pytest.mark.parametrize("translate", ["database", "queries"])
def test_grid_search_with_either_way(route_model, translate):
    from sklearn.model_selection import GridSearchCV, KFold

    from spacp import AppearanceChangePredictor
    from spacp.metrics import PlaceRecognitionScorer
    from spacp.place_recognition import SeqSLAM

    _, X, y = route_model
    search = GridSearchCV(
        AppearanceChangePredictor(random_state=0).set_params(segmenter__n_segments=60),
        {"vocabulary__n_words": [4, 16]},
        scoring=PlaceRecognitionScorer(SeqSLAM(ds=4, match_window=4), translate=translate),
        cv=KFold(n_splits=2, shuffle=False)).fit(X, y)
    # the fold scores are the scorer's own numbers for the refitted fold models
    fold = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=60, vocabulary__n_words=4).fit(X[10:], y[10:])
    expected = PlaceRecognitionScorer(SeqSLAM(ds=4, match_window=4), translate=translate)(
        fold, X[:10], y[:10])
    assert search.cv_results_["split0_test_score"][0] == pytest.approx(expected)


def test_average_precision_equals_scikit_learns_rescaled():
    """With every query's single best match, scikit-learn's average precision over the
    candidates (its recall counts the correct candidates) times correct / GTP is spacp's
    (whose recall counts every query with a true match), ties included."""
    from sklearn.metrics import average_precision_score

    from spacp.metrics import average_precision

    rng = np.random.default_rng(3)
    for _trial in range(20):
        n = 60
        scores = np.round(rng.random(n), 1)  # many ties
        scores[rng.random(n) < 0.2] = np.nan  # queries without candidate
        index = np.where(rng.random(n) < 0.6, np.arange(n), rng.integers(0, n, n))
        c = precision_recall(scores, index, tolerance=0, database_places=np.arange(n))
        ok = ~np.isnan(scores)
        correct = index[ok] == np.arange(n)[ok]
        if not correct.any():
            continue
        ref = average_precision_score(correct, scores[ok]) * correct.sum() / n
        assert average_precision(c) == pytest.approx(ref, abs=1e-12)
        assert c.average_precision() == average_precision(c)


def test_recall_at_k_equals_a_loop():
    from spacp.metrics import recall_at_k

    rng = np.random.default_rng(4)
    S = rng.random((30, 40))
    S[rng.random(S.shape) < 0.1] = np.nan
    S[5] = np.nan  # a query without any candidate: a miss
    qp, dp = np.arange(30) + 3, np.arange(40)
    got = recall_at_k(S, k=(1, 3, 10), tolerance=2, query_places=qp, database_places=dp)
    for k, value in got.items():
        hits = 0
        for i in range(30):
            cand = [j for j in np.argsort(-np.nan_to_num(S[i], nan=-np.inf), kind="stable")
                    if not np.isnan(S[i, j])][:k]
            hits += any(abs(qp[i] - dp[j]) <= 2 for j in cand)
        assert value == pytest.approx(hits / 30)
    assert recall_at_k(S, 40, tolerance=2, query_places=qp, database_places=dp) == \
        pytest.approx(29 / 30)
    for bad, match in (({"k": 0}, "k must be"), ({"k": (1, 2.5)}, "k must be"),
                       ({"tolerance": np.nan}, "tolerance")):
        with pytest.raises(ValueError, match=match):
            recall_at_k(S, **bad)
    with pytest.raises(ValueError, match="matrix"):
        recall_at_k(S[0])


@pytest.mark.parametrize("metric", ["average_precision", "recall_at_1", "recall_at_5"])
def test_scorer_new_metrics(route_model, metric):
    from sklearn.base import clone

    from spacp.metrics import PlaceRecognitionScorer, recall_at_k
    from spacp.place_recognition import BriefGist

    acp, X, y = route_model
    score = PlaceRecognitionScorer(BriefGist(), metric=metric, translate="queries")(acp, X, y)
    predicted = acp.predict(X)
    if metric == "average_precision":
        m = BriefGist().fit(y).predict(predicted)
        expected = precision_recall(m.score, m.index, database_places=np.arange(len(y))
                                    ).average_precision()
    else:
        S = clone(BriefGist()).fit(y).decision_function(predicted)
        expected = recall_at_k(S, int(metric[-1]))
    assert score == pytest.approx(expected)
    assert 0 <= score <= 1
