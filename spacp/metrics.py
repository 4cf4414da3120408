"""Precision and recall of place recognition (reference section 8, decision 8).

Ground truth on aligned sequences: query ``i`` shows database place ``j`` when
``|place_i - place_j| <= tolerance`` (5 frames in the paper).

**Single best match** (the default, as OpenSeqSLAM-style evaluations): every query has at
most one candidate, its best database match, with a score (higher = more confident). For
every threshold ``t`` over the distinct candidate scores (an exact sweep, best to worst), the
accepted queries are those whose candidate scores ``>= t``; a correct accepted candidate is
a true positive, a wrong one a false positive; ``P = TP / (TP + FP)`` (1 when nothing is
accepted) and ``R = TP / GTP``, GTP the number of queries that have a true match, *including
queries that get no candidate at all* (SeqSLAM's first and last ds/2).

**Multi match** (``protocol="multi"``): every entry ``S[i, j] >= t`` of the similarity matrix
is a positive; entries within ``hard_tolerance`` of the truth are the ground truth (the recall
denominator), entries within ``tolerance`` but not ``hard_tolerance`` are ignored.

**Any ground truth**: every metric also takes ``ground_truth=`` (a :class:`GroundTruth`, a
boolean ``(n_query, n_database)`` matrix of hard positives, or the positive database
indices of every query) and ``ground_truth_soft=`` (pairs neither right nor wrong, as
VPR_Tutorial's ``GTsoft``); :meth:`GroundTruth.from_positions` makes one from positions
and a radius in metres (or latitude/longitude). Every form becomes one
:class:`GroundTruth`, validated in one place; aligned sequences are one form of it.

**Ties** are pessimistic (a tied wrong candidate ranks first), and a query whose
similarities are all equal raises a :class:`TiedSimilarityWarning`.
"""

import numbers
import warnings
from dataclasses import dataclass

import numpy as np

from . import _ground_truth as _gt
from ._ground_truth import GroundTruth, TiedSimilarityWarning

__all__ = ["GroundTruth", "PRCurve", "PlaceRecognitionScorer", "TRANSLATE_WAYS",
           "TiedSimilarityWarning", "aligned_curve",
           "aligned_evaluation", "average_precision", "check_translate", "precision_recall",
           "max_f_score",
           "recall_at_k", "recall_at_precision"]


@dataclass(frozen=True)
class PRCurve:
    """A precision-recall curve from an exact threshold sweep.

    Attributes
    ----------
    precision, recall : ndarray of float
        One point per threshold, from the strictest (nothing accepted: P = 1, R = 0) to the
        most lenient.
    thresholds : ndarray of float
        The score threshold of every point (``inf`` for the first).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import precision_recall
    >>> curve = precision_recall(np.array([[0.9, 0.1], [0.2, 0.8]]))
    >>> curve.precision.tolist(), curve.recall.tolist()
    ([1.0, 1.0, 1.0], [0.0, 0.5, 1.0])
    """

    precision: np.ndarray
    recall: np.ndarray
    thresholds: np.ndarray

    def max_f_score(self):
        """The largest F1 score along the curve."""
        return max_f_score(self)

    def recall_at_precision(self, precision=1.0):
        """The largest recall among the points with at least this precision (0 if none)."""
        return recall_at_precision(self, precision)

    def average_precision(self):
        """The area under the curve, as :func:`average_precision` computes it."""
        return average_precision(self)


def _check_tolerance(value, name):
    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or not np.isfinite(value) or value < 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def precision_recall(scores, index=None, *, tolerance=5, protocol="single", query_places=None,
                     database_places=None, hard_tolerance=0, ground_truth=None,
                     ground_truth_soft=None, n_database=None):
    """The precision-recall curve of a place recogniser's output.

    Parameters
    ----------
    scores : ndarray
        Either an ``(n_query, n_database)`` similarity matrix (higher = more similar; NaN
        entries are no candidates), or, with ``index``, the score of every query's single
        candidate (``(n_query,)``; NaN for a query without candidate).
    index : ndarray of int, optional
        The database index of every query's candidate (-1 or any value where ``scores`` is
        NaN). Given by matchers with their own choice of candidate, such as SeqSLAM. Only
        for the single-match protocol. The database's size is then not in ``scores``:
        give ``n_database``, ``database_places`` or ``ground_truth``.
    tolerance : int, default=5
        Frames either side that count as the same place (not used with ``ground_truth``).
    protocol : {"single", "multi"}, default="single"
    query_places, database_places : array_like of numbers, optional
        The place of every query and database frame; default ``0..n-1`` (aligned sequences).
    hard_tolerance : int, default=0
        Multi-match protocol with places only: the true matches (the rest of the
        tolerance band is ignored).
    ground_truth : GroundTruth, bool matrix or list of lists, optional
        Instead of places: a :class:`GroundTruth`, a boolean ``(n_query, n_database)``
        matrix of hard positives (VPR_Tutorial's ``GThard``, transposed), or the positive
        database indices of every query (VPR-Bench's, as
        :func:`spacp.datasets.read_vpr_bench_ground_truth` reads them). See
        :class:`GroundTruth` for positions with a radius.
    ground_truth_soft : bool matrix or list of lists, optional
        Soft positives (VPR_Tutorial's ``GTsoft``): a pair that is soft but not hard is
        left out of the evaluation, neither right nor wrong (as VPR_Tutorial's
        ``createPR``, which lowers such similarities to the minimum).
    n_database : int, optional
        The database's size with ``index`` (else from ``database_places`` or
        ``ground_truth``).

    Returns
    -------
    PRCurve

    Notes
    -----
    Ties (single match from a similarity matrix): when a query's largest similarity is
    shared by several database frames, the match counts as right only if every one of
    them is a hard positive (pessimistic: a matcher that cannot tell the places apart gets
    no credit from where the truth happens to lie); a query whose candidates are all equal
    raises a :class:`TiedSimilarityWarning`. Ties between queries are one step of the
    exact sweep. With ``index`` the matcher's own choice is scored as it is.

    Examples
    --------
    A query whose best match is wrong costs precision; a query without candidate still
    counts in the recall:

    >>> import numpy as np
    >>> from spacp.metrics import precision_recall
    >>> scores = np.array([0.9, 0.7, np.nan, 0.4])
    >>> index = np.array([0, 20, -1, 3])
    >>> c = precision_recall(scores, index, tolerance=1, n_database=40)
    >>> c.precision.round(3).tolist(), c.recall.tolist()
    ([1.0, 1.0, 0.5, 0.667], [0.0, 0.25, 0.25, 0.5])

    The same ground truth as lists of positive database indices:

    >>> positives = [[0, 1], [0, 1, 2], [1, 2, 3], [2, 3, 4]]
    >>> precision_recall(scores, index, ground_truth=positives, n_database=40).recall.tolist()
    [0.0, 0.25, 0.25, 0.5]
    """
    scores, index = _check_pr_input(scores, index, tolerance, protocol, hard_tolerance)
    n_q = len(scores)
    if n_database is not None:
        n_database = _gt._check_count(n_database, "n_database")
    if index is None:
        if n_database is not None and n_database != scores.shape[1]:
            raise ValueError(f"n_database={n_database} but scores has {scores.shape[1]} "
                             "columns")
        n_db = scores.shape[1]
    elif n_database is not None:
        n_db = n_database
    else:
        n_db = None if database_places is None else len(np.atleast_1d(database_places))
    if ground_truth is not None and hard_tolerance != 0:
        raise ValueError("hard_tolerance is for places; with ground_truth give the ignored "
                         "pairs as ground_truth_soft")
    if protocol == "multi" and ground_truth is None:
        gt = _gt.resolve(n_q, n_db, tolerance=hard_tolerance, soft_tolerance=tolerance,
                         query_places=query_places, database_places=database_places)
    else:
        gt = _gt.resolve(n_q, n_db, ground_truth, ground_truth_soft, tolerance=tolerance,
                         query_places=query_places, database_places=database_places)
    if protocol == "multi":
        s, correct, gtp = _multi_match(scores, gt)
    elif index is None:
        s, correct, gtp = _single_match_matrix(scores, gt)
    else:
        s, correct, gtp = _single_match_index(scores, index, gt)
    return _curve(s, correct, gtp)


def _check_pr_input(scores, index, tolerance, protocol, hard_tolerance):
    """The checked scores (float64) and candidate indices of :func:`precision_recall`."""
    if protocol not in ("single", "multi"):
        raise ValueError(f"protocol must be 'single' or 'multi', got {protocol!r}")
    _check_tolerance(tolerance, "tolerance")
    _check_tolerance(hard_tolerance, "hard_tolerance")
    if hard_tolerance > tolerance:
        raise ValueError(f"hard_tolerance={hard_tolerance!r} is larger than "
                         f"tolerance={tolerance!r}")
    scores = np.asarray(scores)
    if scores.dtype.kind not in "biuf":
        raise ValueError(f"scores must be real numbers, got dtype {scores.dtype}")
    scores = scores.astype(np.float64)
    if scores.size == 0:
        raise ValueError(f"scores is empty (shape {scores.shape}): no query to evaluate")
    if index is None:
        if scores.ndim != 2:
            raise ValueError(f"scores must be an (n_query, n_database) matrix, got shape {scores.shape}")
        return scores, None
    if protocol == "multi":
        raise ValueError("the multi-match protocol needs the similarity matrix, not one candidate per query")
    index = np.asarray(index)
    if index.dtype.kind not in "iu":
        raise ValueError(f"index must hold integer database indices, got dtype {index.dtype}")
    if scores.ndim != 1 or index.shape != scores.shape:
        raise ValueError(f"scores and index must be 1-D of the same length, got {scores.shape} and {index.shape}")
    return scores, index


def _without_ignored(S, gt, copy=True):
    """The similarity matrix as float64 with the ignored (soft-only) pairs NaN: they are
    no candidates (a copy when there are any, or when ``copy``)."""
    S = (np.array(S, dtype=np.float64) if copy or gt.n_ignored
         else np.asarray(S, dtype=np.float64))
    if gt.n_ignored:
        rows, cols = gt._split(gt._ignore)
        S[rows, cols] = np.nan
    return S


def _multi_match(scores, gt):
    """Every (query, database) score: correct when a hard positive, ignored when soft
    only; every hard positive counts in the recall."""
    S = _without_ignored(scores, gt, copy=False)  # scores: already this call's copy
    _gt.warn_if_tied(S)
    valid = ~np.isnan(S)
    return S[valid], gt.to_matrix()[valid], gt.n_hard


def _single_match_matrix(scores, gt):
    """Every query's best candidate, correct when every database frame tied at its score
    is a hard positive (pessimistic ties); every query with a hard positive counts in the
    recall, with or without a candidate."""
    S = _without_ignored(scores, gt, copy=False)  # scores: already this call's copy
    _gt.warn_if_tied(S)
    n_q = len(S)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # rows without candidate: NaN
        best = np.nanmax(S, axis=1)
    has = ~np.isnan(best)
    n_tied = np.sum(S == best[:, None], axis=1)
    rows, cols = gt._split(gt._hard)
    n_hard_tied = np.bincount(rows[S[rows, cols] == best[rows]], minlength=n_q)
    correct = has & (n_tied == n_hard_tied)
    return best[has], correct[has], int(gt.has_positive().sum())


def _single_match_index(scores, index, gt):
    """Every query's own candidate: correct when a hard positive, left out when soft
    only (neither right nor wrong)."""
    has = ~np.isnan(scores)
    if has.any() and (index[has].min() < 0 or index[has].max() >= gt.n_database):
        raise ValueError(f"a candidate index lies outside the database (0..{gt.n_database - 1})")
    queries = np.flatnonzero(has)
    candidates = index[has].astype(np.int64)
    keep = ~gt.is_ignored(queries, candidates)
    queries, candidates = queries[keep], candidates[keep]
    return (scores[queries], gt.is_hard(queries, candidates),
            int(gt.has_positive().sum()))


def _curve(s, correct, gtp):
    """The precision-recall curve of scored decisions, one point per distinct score."""
    order = np.argsort(-s, kind="stable")
    s, correct = s[order], correct[order]
    tp = np.cumsum(correct)
    fp = np.cumsum(~correct)
    last_of_tie = np.r_[s[1:] != s[:-1], True] if len(s) else np.zeros(0, bool)
    tp, fp, thr = tp[last_of_tie], fp[last_of_tie], s[last_of_tie]
    precision = np.r_[1.0, tp / np.maximum(tp + fp, 1)]
    recall = np.r_[0.0, tp / gtp] if gtp else np.zeros(len(tp) + 1)
    return PRCurve(precision, recall, np.r_[np.inf, thr])


def _as_curve(curve, index, kwargs, name):
    """A PRCurve as it is, or the curve of scores (with ``index`` and the keyword
    arguments of :func:`precision_recall`: ``ground_truth=`` and the rest)."""
    if isinstance(curve, PRCurve):
        if index is not None or kwargs:
            raise ValueError(f"{name}: the curve is given; index and "
                             f"{', '.join(sorted(kwargs)) or 'the ground truth'} are for "
                             "scores")
        return curve
    return precision_recall(curve, index, **kwargs)


def max_f_score(curve, index=None, **kwargs):
    """The largest F1 score ``2 P R / (P + R)`` over the points of a curve.

    Parameters
    ----------
    curve : PRCurve, or scores
        A curve, or what :func:`precision_recall` takes (a similarity matrix, or scores
        with ``index``), with its keyword arguments (``ground_truth=``, ...).
    index : ndarray of int, optional
    **kwargs
        Of :func:`precision_recall`, for scores.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import PRCurve, max_f_score
    >>> max_f_score(PRCurve(np.array([1.0, 0.5]), np.array([0.0, 1.0]), np.array([np.inf, 0])))
    0.6666666666666666
    >>> max_f_score(np.array([[0.9, 0.1], [0.8, 0.2]]), ground_truth=[[0], [1]])
    0.6666666666666666
    """
    curve = _as_curve(curve, index, kwargs, "max_f_score")
    p, r = curve.precision, curve.recall
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(p + r > 0, 2 * p * r / (p + r), 0.0)
    return float(f.max()) if f.size else 0.0


def recall_at_precision(curve, precision=1.0, *, index=None, **kwargs):
    """The largest recall among the points whose precision is at least ``precision``.

    Parameters
    ----------
    curve : PRCurve, or scores
        As in :func:`max_f_score`.
    precision : float, default=1.0
        From 0 to 1.
    index : ndarray of int, optional
    **kwargs
        Of :func:`precision_recall` (``ground_truth=``, ...), for scores.

    Returns
    -------
    float
        0 if no point reaches the precision with a positive recall.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import PRCurve, recall_at_precision
    >>> c = PRCurve(np.array([1.0, 1.0, 0.5]), np.array([0.0, 0.3, 0.6]), np.array([np.inf, 2, 1]))
    >>> recall_at_precision(c, 1.0), recall_at_precision(c, 0.5)
    (0.3, 0.6)
    >>> recall_at_precision(np.array([[0.9, 0.1], [0.8, 0.2]]), ground_truth=[[0], [1]])
    0.5
    """
    if isinstance(precision, np.ndarray) and precision.ndim == 0:
        precision = precision[()]  # np.array(0.5): the number it holds
    if (isinstance(precision, (bool, np.bool_)) or not isinstance(precision, numbers.Real)
            or not 0 <= precision <= 1):  # NaN fails the range too
        raise ValueError(f"precision must be a number from 0 to 1, got {precision!r}")
    curve = _as_curve(curve, index, kwargs, "recall_at_precision")
    ok = curve.precision >= precision - 1e-12
    return float(curve.recall[ok].max()) if ok.any() else 0.0


def average_precision(curve, index=None, **kwargs):
    """The area under a precision-recall curve: ``sum_k (R_k - R_{k-1}) P_k`` over its
    points (the step interpolation of scikit-learn's ``average_precision_score``), with
    spacp's recall, whose denominator counts every query that has a true match.

    Parameters
    ----------
    curve : PRCurve, or scores
        As in :func:`max_f_score`.
    index : ndarray of int, optional
    **kwargs
        Of :func:`precision_recall` (``ground_truth=``, ...), for scores.

    Returns
    -------
    float
        In [0, 1]; it reaches 1 only if every query gets a correct candidate ranked above
        every wrong one.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import PRCurve, average_precision
    >>> c = PRCurve(np.array([1.0, 1.0, 0.5]), np.array([0.0, 0.5, 0.5]), np.array([np.inf, 2, 1]))
    >>> average_precision(c)
    0.5
    >>> average_precision(np.array([[0.9, 0.1], [0.8, 0.2]]), ground_truth=[[0], [1]])
    0.5
    """
    curve = _as_curve(curve, index, kwargs, "average_precision")
    r, p = np.asarray(curve.recall, float), np.asarray(curve.precision, float)
    return float(np.sum(np.diff(r) * p[1:])) if r.size > 1 else 0.0


def recall_at_k(similarity, k=(1, 5, 10), *, tolerance=5, query_places=None,
                database_places=None, ground_truth=None, ground_truth_soft=None):
    """Recall@K: the share of queries with a true match among their K most similar
    database frames (VPR_Tutorial's ``recallAtK``).

    Parameters
    ----------
    similarity : ndarray, shape (n_query, n_database)
        Higher = more similar (a matcher's ``decision_function``); NaN entries are no
        candidates, so a query whose entries are all NaN counts as a miss.
    k : int or sequence of int, default=(1, 5, 10)
        Positive integers (a float such as ``1.0`` is refused: say ``1``).
    tolerance : int, default=5
        A database frame within ``tolerance`` places of the query's is a true match (not
        used with ``ground_truth``).
    query_places, database_places : array_like of numbers, optional
        Default ``0..n-1`` (aligned sequences).
    ground_truth, ground_truth_soft : optional
        As in :func:`precision_recall`: a :class:`GroundTruth`, a boolean matrix or lists
        of positive database indices; soft-only pairs are no candidates.

    Returns
    -------
    float or dict of int to float
        One recall per K (a float for an int ``k``); every query with a true match counts
        in the denominator.

    Notes
    -----
    Ties are pessimistic: a query's first true match ranks after every wrong candidate
    whose similarity is at least its own, so a constant similarity matrix scores 0 for
    every K below the number of wrong candidates (not the share of the truth that lies
    at low indices), and a :class:`TiedSimilarityWarning` names the queries whose
    similarities are all equal.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import recall_at_k
    >>> S = np.array([[0.9, 0.1, 0.0], [0.8, 0.1, 0.7], [0.0, 0.2, 0.1]])
    >>> recall_at_k(S, k=(1, 2), tolerance=0)
    {1: 0.3333333333333333, 2: 0.6666666666666666}
    >>> recall_at_k(S, k=1, ground_truth=[[0], [2], [1]])
    0.6666666666666666
    """
    single = isinstance(k, numbers.Integral) and not isinstance(k, bool)
    if single:
        ks = [k]
    elif isinstance(k, (str, bytes)) or not hasattr(k, "__iter__"):
        ks = None
    else:
        ks = list(k)
    if not ks or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 1
                         for v in ks):
        raise ValueError(f"k must be a positive integer or a sequence of them (such as 1 "
                         f"or (1, 5, 10)), got {k!r}")
    _check_tolerance(tolerance, "tolerance")
    S = np.asarray(similarity)
    if S.dtype.kind not in "biuf":
        raise ValueError(f"similarity must be real numbers, got dtype {S.dtype}")
    if S.ndim != 2 or S.size == 0:
        raise ValueError(f"similarity must be a non-empty (n_query, n_database) matrix, got "
                         f"shape {S.shape}")
    n_q, n_db = S.shape
    gt = _gt.resolve(n_q, n_db, ground_truth, ground_truth_soft, tolerance=tolerance,
                     query_places=query_places, database_places=database_places)
    S = _without_ignored(S, gt, copy=False)  # read only here
    _gt.warn_if_tied(S)
    rows, cols = gt._split(gt._hard)
    values = S[rows, cols]
    best = np.full(n_q, -np.inf)
    ok = ~np.isnan(values)
    np.maximum.at(best, rows[ok], values[ok])
    found = np.isfinite(best) | np.bincount(rows[ok & (values == -np.inf)], minlength=n_q).astype(bool)
    # wrong candidates at or above the best true match (pessimistic ties)
    at_or_above = np.sum(S >= best[:, None], axis=1)
    true_at_or_above = np.bincount(rows[ok & (values >= best[rows])], minlength=n_q)
    rank = np.where(found, at_or_above - true_at_or_above, n_db)
    has_truth = gt.has_positive()
    denominator = max(1, int(has_truth.sum()))
    out = {int(v): float(np.sum(rank[has_truth] < v) / denominator) for v in ks}
    return out[int(ks[0])] if single else out


def _check_aligned(database, queries, ground_truth):
    """Aligned sequences (no ``ground_truth``) are as long as each other, and sequences:
    query ``i`` shows database frame ``i``'s place, so one frame more or less on either
    side is a mistake, not a sequence to score."""
    from ._validation import is_single_image  # light: scikit-learn's checks load here

    for name, images in (("database", database), ("queries", queries)):
        if is_single_image(images):
            raise ValueError(f"{name} is one image; pass a sequence of frames (a list, an "
                             "(n, H, W, 3) array or an ImageSequence)")
    if ground_truth is None and len(database) != len(queries):
        raise ValueError(f"the database has {len(database)} frames but the queries "
                         f"{len(queries)}: aligned sequences show frame i's place in both "
                         "(pass ground_truth for sequences that are not aligned)")


def aligned_curve(matcher, database, queries, tolerance=5, *, ground_truth=None,
                  ground_truth_soft=None):
    """The precision-recall curve of ``matcher`` (cloned) matching aligned sequences:
    query ``i`` shows the place of database frame ``i`` (or, with ``ground_truth``, the
    places it says: the sequences need not be aligned then).

    Parameters
    ----------
    matcher : PlaceMatcher
    database, queries : list of images (or ImageSequence), aligned
    tolerance : int, default=5
    ground_truth, ground_truth_soft : optional
        As in :func:`precision_recall`, of shape ``(len(queries), len(database))``.

    Returns
    -------
    PRCurve

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import aligned_curve
    >>> from spacp.place_recognition import BriefGist
    >>> rng = np.random.default_rng(0)
    >>> frames = [rng.integers(0, 256, (60, 60), dtype=np.uint8) for _ in range(5)]
    >>> aligned_curve(BriefGist(), frames, frames, tolerance=0).max_f_score()
    1.0
    """
    from sklearn.base import clone  # light: spacp.metrics loads scikit-learn only here

    _check_aligned(database, queries, ground_truth)
    matches = clone(matcher).fit(database).predict(queries)
    return precision_recall(matches.score, matches.index, tolerance=tolerance,
                            n_database=len(database), ground_truth=ground_truth,
                            ground_truth_soft=ground_truth_soft)


_SCORER_METRICS = ("max_f", "recall_at_100", "average_precision", "recall_at_1", "recall_at_5",
                   "recall_at_10")

#: the two ways to use a prediction in place recognition (``translate=``)
TRANSLATE_WAYS = ("database", "queries")


def check_translate(translate, allow_both=False):
    """``translate`` checked: "database" or "queries" (or "both" where allowed).

    Parameters
    ----------
    translate : str
    allow_both : bool, default=False

    Returns
    -------
    str

    Examples
    --------
    >>> from spacp.metrics import check_translate
    >>> check_translate("database")
    'database'
    """
    known = TRANSLATE_WAYS + (("both",) if allow_both else ())
    if not isinstance(translate, str) or translate not in known:
        raise ValueError(f"translate must be one of {', '.join(map(repr, known))}, got "
                         f"{translate!r}")
    return translate


def aligned_evaluation(matcher, database, queries, tolerance=5, k=(1, 5), *,
                       ground_truth=None, ground_truth_soft=None):
    """:func:`aligned_curve` and :func:`recall_at_k` of one matching, the query features
    computed once: the single best matches give the curve, the similarity matrix Recall@K.

    The two need not agree where a matcher's match is not the best of its similarity:
    an :class:`~spacp.place_recognition.OnlineSeqSLAM`'s curve is its online answer
    (``trajectory="trailing"`` included), its Recall@K the batch's similarity of centred
    trajectories (which looks ``ds / 2`` frames ahead).

    Parameters
    ----------
    matcher : PlaceMatcher
    database, queries : list of images (or ImageSequence), aligned
    tolerance : int, default=5
    k : sequence of int, default=(1, 5)
    ground_truth, ground_truth_soft : optional
        As in :func:`precision_recall`, of shape ``(len(queries), len(database))``
        (then the sequences need not be aligned).

    Returns
    -------
    curve : PRCurve
    recall : dict of int to float

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import aligned_evaluation
    >>> from spacp.place_recognition import BriefGist
    >>> rng = np.random.default_rng(0)
    >>> frames = [rng.integers(0, 256, (60, 60), dtype=np.uint8) for _ in range(5)]
    >>> curve, recall = aligned_evaluation(BriefGist(), frames, frames, tolerance=0)
    >>> curve.max_f_score(), recall
    (1.0, {1: 1.0, 5: 1.0})
    """
    from sklearn.base import clone  # light: spacp.metrics loads scikit-learn only here

    _check_aligned(database, queries, ground_truth)
    m = clone(matcher).fit(database)
    features = m.transform(queries)
    gt = _gt.resolve(len(queries), len(database), ground_truth, ground_truth_soft,
                     tolerance=tolerance)
    matches = m.match(features)
    curve = precision_recall(matches.score, matches.index, ground_truth=gt)
    return curve, recall_at_k(m.similarity(features), tuple(k), ground_truth=gt)


class PlaceRecognitionScorer:
    """A scikit-learn scorer that rates an appearance change predictor by place recognition.

    ``scorer(predictor, X, y)`` predicts the target condition from ``X`` (source images,
    aligned with the target images ``y``), matches with a clone of ``matcher`` and returns
    the metric of the precision-recall curve. Which sequence is translated is the
    ``translate`` choice, and with SeqSLAM it matters (its contrast enhancement normalises
    every query over a window of database frames, and its trajectories run along the
    database):

    - ``"database"`` (default): the predictions of ``X`` are the database, translated once,
      offline, into the target condition; the real ``y`` are the queries. On the real
      Nordland frames this is the way prediction helps (docs/experiments.md).
    - ``"queries"``: the real ``y`` are the database and every query is translated.

    Parameters
    ----------
    matcher : PlaceMatcher
        E.g. ``SeqSLAM(ds=10)`` or ``BriefGist()``.
    tolerance : int, default=5
    metric : str, default="max_f"
        ``"max_f"``, ``"recall_at_100"``, ``"average_precision"``, ``"recall_at_1"``,
        ``"recall_at_5"`` or ``"recall_at_10"``.
        The max F-score, the recall at 100% precision and the area under the curve come
        from the matcher's single best match per query (``predict``); Recall@K from its
        similarity matrix (``decision_function``).
    translate : {"database", "queries"}, default="database"
    ground_truth, ground_truth_soft : optional
        As in :func:`precision_recall`: which database frames show every query's place,
        of shape ``(n_query, n_database)`` of the matching this ``translate`` makes
        (``(len(y), len(X))`` for ``"database"``, ``(len(X), len(y))`` for
        ``"queries"``); default: aligned within ``tolerance``. A fixed matrix describes
        the whole ``X``, ``y``: it does not follow a cross-validation split.

    Examples
    --------
    >>> from spacp import AppearanceChangePredictor
    >>> from spacp.datasets import make_route
    >>> from spacp.metrics import PlaceRecognitionScorer
    >>> from spacp.place_recognition import SeqSLAM
    >>> route = make_route(n_frames=16, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> acp = AppearanceChangePredictor(random_state=0).set_params(
    ...     segmenter__n_segments=60, vocabulary__n_words=16)
    >>> acp = acp.fit(route["summer"], route["winter"])
    >>> for way in ("database", "queries"):
    ...     scorer = PlaceRecognitionScorer(SeqSLAM(ds=4), translate=way)
    ...     assert 0.0 <= scorer(acp, route["summer"], route["winter"]) <= 1.0
    """

    def __init__(self, matcher, tolerance=5, metric="max_f", translate="database",
                 ground_truth=None, ground_truth_soft=None):
        if metric not in _SCORER_METRICS:
            raise ValueError(f"metric must be one of {', '.join(map(repr, _SCORER_METRICS))}, "
                             f"got {metric!r}")
        self.matcher = matcher
        self.tolerance = tolerance
        self.metric = metric
        self.translate = check_translate(translate)
        self.ground_truth = ground_truth
        self.ground_truth_soft = ground_truth_soft

    def _sequences(self, predictor, X, y):
        """(database, queries) of this way."""
        predicted = predictor.predict(X)
        predicted = [predicted] if isinstance(predicted, np.ndarray) else list(predicted)
        return (predicted, y) if self.translate == "database" else (y, predicted)

    def curve(self, predictor, X, y):
        """The precision-recall curve behind the score."""
        return aligned_curve(self.matcher, *self._sequences(predictor, X, y), self.tolerance,
                             ground_truth=self.ground_truth,
                             ground_truth_soft=self.ground_truth_soft)

    def __call__(self, predictor, X, y):
        if self.metric.startswith("recall_at_") and self.metric != "recall_at_100":
            from sklearn.base import clone  # light: spacp.metrics loads scikit-learn only here

            database, queries = self._sequences(predictor, X, y)
            S = clone(self.matcher).fit(database).decision_function(queries)
            return recall_at_k(S, int(self.metric.rsplit("_", 1)[1]), tolerance=self.tolerance,
                               ground_truth=self.ground_truth,
                               ground_truth_soft=self.ground_truth_soft)
        c = self.curve(predictor, X, y)
        if self.metric == "max_f":
            return c.max_f_score()
        if self.metric == "average_precision":
            return c.average_precision()
        return c.recall_at_precision(1.0)

    def __repr__(self):
        return (f"PlaceRecognitionScorer({self.matcher!r}, tolerance={self.tolerance}, "
                f"metric={self.metric!r}, translate={self.translate!r})")
