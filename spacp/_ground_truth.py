"""Ground truth of place recognition in every form the field writes it, as one compact type.

Every form (aligned sequences with a tolerance, 1-D places, a boolean matrix, lists of
positive database indices per query, positions with a radius) becomes a
:class:`GroundTruth`: the sorted, unique keys ``query * n_database + database`` of the
hard positives and of the ignored (soft-only) pairs. Nothing dense is built for the sparse
forms, and every metric validates its ground truth here, in one place.
"""

import math
import numbers
import warnings

import numpy as np

__all__ = ["GroundTruth", "TiedSimilarityWarning"]

#: the mean Earth radius (IUGG) in metres, for latitude/longitude positions
EARTH_RADIUS_M = 6_371_008.8

_METRICS = ("euclidean", "haversine")


class TiedSimilarityWarning(UserWarning):
    """Some queries have all their similarities equal: their best match is arbitrary.

    spacp's metrics count such ties pessimistically (see
    :func:`spacp.metrics.recall_at_k`); a matcher's ``predict`` picks the lowest database
    index. Either way the number says nothing about the matcher on those queries (an
    all-black frame, a tunnel).

    Examples
    --------
    >>> import warnings
    >>> import numpy as np
    >>> from spacp.metrics import TiedSimilarityWarning, recall_at_k
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     r = recall_at_k(np.zeros((3, 3)), k=1, tolerance=0)
    >>> r, caught[0].category is TiedSimilarityWarning
    (0.0, True)
    """


def warn_if_tied(S, what="similarities"):
    """Warn (:class:`TiedSimilarityWarning`) when a query with at least two candidates
    (non-NaN entries) has them all equal."""
    S = np.asarray(S, float)
    if S.ndim != 2 or S.shape[1] < 2:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows
        hi, lo = np.nanmax(S, axis=1), np.nanmin(S, axis=1)
    n_candidates = np.sum(~np.isnan(S), axis=1)
    tied = (n_candidates >= 2) & (hi == lo)
    if tied.any():
        first = int(np.flatnonzero(tied)[0])
        warnings.warn(
            f"{int(tied.sum())} of {len(S)} queries (the first: query {first}) have all their "
            f"{what} equal: their best match is arbitrary (a blank or dark frame?); metrics "
            "count such ties pessimistically", TiedSimilarityWarning, stacklevel=3)


def _check_count(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_pairs(n_query, n_database):
    """A ValueError when the ``(n_query, n_database)`` pairs cannot be keyed by int64
    (``query * n_database + frame``)."""
    if n_query * n_database >= 2**63:
        raise ValueError(f"{n_query} queries x {n_database} database frames is more pairs "
                         f"than a ground truth can index (2**63)")


def _finite(value):
    """math.isfinite that takes ints past numpy's (10**30) and calls those past a float's
    range (10**400) infinite."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def check_radius(value, name, allow_none=False):
    if value is None and allow_none:
        return None
    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or not _finite(value) or value < 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _check_radii(radius, soft_radius, name, soft_name):
    """A hard radius and an optional soft one, checked: both finite and >= 0, the soft
    one at least the hard one; returned as floats (the soft one None when not given)."""
    radius = check_radius(radius, name)
    soft_radius = check_radius(soft_radius, soft_name, allow_none=True)
    if soft_radius is not None and soft_radius < radius:
        raise ValueError(f"{soft_name}={soft_radius} is smaller than {name}={radius}")
    return radius, soft_radius


def _numbers(values, name, ndim):
    """``values`` as a float array of ``ndim`` dimensions, finite, with errors naming it."""
    if isinstance(values, (str, bytes)):
        raise ValueError(f"{name} must be numbers, got the string {values!r}")
    try:
        array = np.asarray(values)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{name} must be an array of numbers ({exc})") from None
    if array.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be numbers, got dtype {array.dtype}"
                         + (" (strings)" if array.dtype.kind in "USO" else ""))
    if array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} is empty")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} has NaN or infinite values")
    return array


def _int_array(values, name):
    """``values`` as an int64 array: integers only (a float, a bool or an int past int64
    is a ValueError naming ``name``, not a truncated or wrapped index)."""
    try:
        a = np.asarray(values)
    except Exception as exc:  # ragged lists
        raise ValueError(f"{name} must be an array of integers: {exc}") from None
    if a.size == 0:
        return np.zeros(a.shape, np.int64)
    if a.dtype.kind not in "iu":
        raise ValueError(f"{name} must be integers, got {a.dtype} values")
    if a.dtype.kind == "u" and a.max() >= 2**63:
        raise ValueError(f"{name} must be integers below 2**63, got {a.max()}")
    return a.astype(np.int64, copy=False)


def _sorted_unique(values):
    """Sorted distinct int64 values (a sort; NumPy 2's hashing ``np.unique`` is several
    times slower on millions of keys)."""
    values = np.sort(np.asarray(values, np.int64).ravel())
    if values.size < 2:
        return values
    return values[np.r_[True, values[1:] != values[:-1]]]


def _keys(rows, cols, n_database):
    return _sorted_unique(np.asarray(rows, np.int64) * n_database + np.asarray(cols, np.int64))


def _pairs_1d(qp, dp, tolerance):
    """Every (query, database) pair with ``|qp - dp| <= tolerance``, by sorting (no dense
    matrix)."""
    order = np.argsort(dp, kind="stable")
    sd = dp[order]
    widen = tolerance + 1e-9 * (1.0 + tolerance + np.abs(qp))
    lo = np.searchsorted(sd, qp - widen, "left")
    hi = np.searchsorted(sd, qp + widen, "right")
    counts = hi - lo
    rows = np.repeat(np.arange(len(qp)), counts)
    starts = np.cumsum(counts) - counts
    pos = np.arange(int(counts.sum())) - np.repeat(starts, counts) + np.repeat(lo, counts)
    cols = order[pos]
    keep = np.abs(qp[rows] - dp[cols]) <= tolerance
    return rows[keep], cols[keep]


def _pairs_aligned_database(qp, n_database, tolerance):
    """Every (query, frame) pair with ``|qp - frame| <= tolerance`` for the frames
    ``0..n_database-1``, as :func:`_pairs_1d` finds them (in float64), each query's
    candidates only the frames of its own window: a few float spacings of slack either
    side, then the exact check."""
    slack = 2.0 + 4.0 * (np.spacing(np.abs(qp)) + np.spacing(tolerance))
    lo_f = np.ceil(qp - tolerance - slack)
    hi_f = np.floor(qp + tolerance + slack) + 1
    # to int64 through the largest float64 below 2**63, then against n_database in integers
    # (a float n_database rounds: 2**53 + 1 would lose its last frame)
    top = 2.0**63 - 1024
    lo = np.minimum(np.clip(lo_f, 0, top).astype(np.int64), n_database)
    hi = np.where(hi_f >= top, n_database,
                  np.minimum(np.clip(hi_f, 0, top).astype(np.int64), n_database))
    counts = np.maximum(hi - lo, 0)
    rows = np.repeat(np.arange(len(qp)), counts)
    starts = np.cumsum(counts) - counts
    cols = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(starts - lo, counts)
    keep = np.abs(qp[rows] - cols.astype(np.float64)) <= tolerance
    return rows[keep], cols[keep]


def _haversine(a, b):
    """Great-circle distance in metres between rows of (latitude, longitude) in degrees."""
    la, lb = np.radians(a[:, 0]), np.radians(b[:, 0])
    dlat, dlon = lb - la, np.radians(b[:, 1] - a[:, 1])
    h = np.sin(dlat / 2) ** 2 + np.cos(la) * np.cos(lb) * np.sin(dlon / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def _unit_xyz(latlon):
    lat, lon = np.radians(latlon[:, 0]), np.radians(latlon[:, 1])
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)


def _pairs_nd(qp, dp, radius, metric):
    """Every pair within ``radius`` (Euclidean, or haversine metres): candidates from a
    KD-tree with a slightly larger radius, then the exact distance."""
    from scipy.spatial import cKDTree  # light: scipy.spatial only for positions

    if metric == "haversine":
        a, b = _unit_xyz(qp), _unit_xyz(dp)
        angle = min(radius / EARTH_RADIUS_M, np.pi)
        search = 2 * np.sin(angle / 2) * (1 + 1e-6) + 1e-9  # the chord on the unit sphere
    else:
        a, b = qp, dp
        scale = max(1.0, float(np.abs(qp).max()), float(np.abs(dp).max()))
        search = radius * (1 + 1e-6) + 1e-9 * scale
    found = cKDTree(a).sparse_distance_matrix(cKDTree(b), search, output_type="ndarray")
    rows, cols = found["i"].astype(np.int64), found["j"].astype(np.int64)
    if metric == "euclidean":
        d = np.sqrt(((qp[rows] - dp[cols]) ** 2).sum(axis=1))
    else:
        d = _haversine(qp[rows], dp[cols])
    keep = d <= radius
    return rows[keep], cols[keep]


class GroundTruth:
    """Which database frames show the place of every query: hard positives (a match is
    right) and, optionally, soft positives (a match is neither right nor wrong).

    Every metric of :mod:`spacp.metrics` takes one as ``ground_truth=`` (or any form a
    class method below takes, converted the same way). Soft positives follow VPR_Tutorial's
    ``GTsoft``: pairs that are soft but not hard are left out of the evaluation (they are
    no candidates: neither a true nor a false positive). Stored compactly (the sorted keys
    ``query * n_database + database`` of the positive pairs), so that aligned sequences or
    positions of tens of thousands of frames never need an ``(n_query, n_database)``
    matrix.

    Build one with :meth:`from_matrix`, :meth:`from_lists`, :meth:`from_positions`,
    :meth:`from_places` or :meth:`aligned`.

    Parameters
    ----------
    n_query, n_database : int
    hard_keys, ignore_keys : array_like of int
        The sorted keys ``query * n_database + database`` of the hard positives and of the
        ignored pairs (soft but not hard). Use the class methods instead.

    Attributes
    ----------
    shape : (int, int)
        ``(n_query, n_database)``.
    n_hard, n_ignored : int
        Hard positive pairs and ignored (soft only) pairs.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.metrics import GroundTruth
    >>> gt = GroundTruth.aligned(4, tolerance=1)
    >>> gt.positives(0).tolist(), gt.positives(2).tolist()
    ([0, 1], [1, 2, 3])
    >>> GroundTruth.from_lists([[0, 1], [0, 1, 2], [1, 2, 3], [2, 3]], 4) == gt
    True
    """

    def __init__(self, n_query, n_database, hard_keys, ignore_keys=()):
        self.n_query = _check_count(n_query, "n_query")
        self.n_database = _check_count(n_database, "n_database")
        _check_pairs(self.n_query, self.n_database)
        self._hard = _sorted_unique(_int_array(hard_keys, "hard_keys"))
        ignore = _sorted_unique(_int_array(ignore_keys, "ignore_keys"))
        self._ignore = ignore[~self._contains(self._hard, ignore // max(self.n_database, 1),
                                              ignore % max(self.n_database, 1))]
        size = self.n_query * self.n_database
        for keys in (self._hard, self._ignore):
            if keys.size and (keys[0] < 0 or keys[-1] >= size):
                raise ValueError("a ground-truth pair lies outside the (n_query, n_database) "
                                 f"= {self.shape} matrix")

    @property
    def shape(self):
        """The ``(n_query, n_database)`` of the matrices this ground truth scores."""
        return (self.n_query, self.n_database)

    @property
    def n_hard(self):
        """The number of true (query, database) pairs."""
        return int(self._hard.size)

    @property
    def n_ignored(self):
        """The number of (query, database) pairs left out of the scoring."""
        return int(self._ignore.size)

    def __eq__(self, other):
        if not isinstance(other, GroundTruth):
            return NotImplemented
        return (self.shape == other.shape and np.array_equal(self._hard, other._hard)
                and np.array_equal(self._ignore, other._ignore))

    __hash__ = None

    def __repr__(self):
        return (f"GroundTruth({self.n_query} queries, {self.n_database} database frames, "
                f"{self.n_hard} hard positive pairs, {self.n_ignored} soft-only pairs "
                "ignored)")

    # -- the forms -----------------------------------------------------------------------

    @classmethod
    def from_matrix(cls, hard, soft=None):
        """From a boolean ``(n_query, n_database)`` matrix (NumPy or SciPy sparse) of hard
        positives, and optionally one of soft positives (VPR_Tutorial's ``GThard`` and
        ``GTsoft``, transposed: VPR_Tutorial puts the database on the rows).

        Parameters
        ----------
        hard : array_like of bool, or scipy.sparse matrix, shape (n_query, n_database)
            Numbers are accepted when they are all 0 or 1.
        soft : same, optional

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.from_matrix(np.eye(3, dtype=bool)).positives(1).tolist()
        [1]
        """
        n_q, n_db, keys = _matrix_keys(hard, "ground_truth")
        ignore = ()
        if soft is not None:
            s_q, s_db, ignore = _matrix_keys(soft, "ground_truth_soft")
            if (s_q, s_db) != (n_q, n_db):
                raise ValueError(f"ground_truth_soft has shape {(s_q, s_db)} but ground_truth "
                                 f"has {(n_q, n_db)}")
        return cls(n_q, n_db, keys, ignore)

    @classmethod
    def from_lists(cls, positives, n_database, soft=None):
        """From the positive database indices of every query (VPR-Bench's
        ``ground_truth_new.npy`` rows: ``[query index, positives]``, the positives here).

        Parameters
        ----------
        positives : sequence of (sequence of int, or int)
            ``positives[i]``: the database indices that show query ``i``'s place (may be
            empty: a query without a true match).
        n_database : int
        soft : same form, optional
            Soft positives (neither right nor wrong unless also hard).

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> gt = GroundTruth.from_lists([[0, 1], [], 2], n_database=3)
        >>> gt.n_hard, gt.positives(2).tolist()
        (3, [2])
        """
        n_database = _check_count(n_database, "n_database")
        n_q, keys = _list_keys(positives, n_database, "ground_truth")
        ignore = ()
        if soft is not None:
            s_q, ignore = _list_keys(soft, n_database, "ground_truth_soft")
            if s_q != n_q:
                raise ValueError(f"ground_truth_soft lists {s_q} queries but ground_truth "
                                 f"{n_q}")
        return cls(n_q, n_database, keys, ignore)

    @classmethod
    def from_positions(cls, query_positions, database_positions, radius, *,
                       soft_radius=None, metric="euclidean"):
        """From the position of every frame: a database frame within ``radius`` of the
        query's position is a hard positive (within ``soft_radius``, a soft one).

        Parameters
        ----------
        query_positions, database_positions : array_like, shape (n, d)
            Coordinates in metres (``d`` = 1, 2 or 3; a 1-D array is one coordinate), or,
            with ``metric="haversine"``, ``(latitude, longitude)`` in degrees.
        radius : float
            Metres (the distance is at most the radius; 25 m for Pittsburgh and Tokyo
            24/7).
        soft_radius : float, optional
            At least ``radius``.
        metric : {"euclidean", "haversine"}, default="euclidean"
            ``"haversine"``: the great-circle distance on a sphere of the Earth's mean
            radius (6,371,008.8 m).

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.metrics import GroundTruth
        >>> db = np.array([[0.0, 0.0], [10.0, 0.0], [30.0, 0.0]])
        >>> gt = GroundTruth.from_positions(np.array([[8.0, 0.0]]), db, radius=10)
        >>> gt.positives(0).tolist()
        [0, 1]
        >>> lund, malmo = [55.7047, 13.1910], [55.6050, 13.0038]
        >>> GroundTruth.from_positions([lund], [malmo], 20_000, metric="haversine").n_hard
        1
        """
        if metric not in _METRICS:
            raise ValueError(f"metric must be one of {_METRICS}, got {metric!r}")
        radius, soft_radius = _check_radii(radius, soft_radius, "radius", "soft_radius")
        q = _positions(query_positions, "query_positions", metric)
        d = _positions(database_positions, "database_positions", metric)
        if q.shape[1] != d.shape[1]:
            raise ValueError(f"query_positions have {q.shape[1]} coordinates but "
                             f"database_positions {d.shape[1]}")
        n_q, n_db = len(q), len(d)

        def keys(r):
            if q.shape[1] == 1 and metric == "euclidean":
                rows, cols = _pairs_1d(q[:, 0], d[:, 0], r)
            else:
                rows, cols = _pairs_nd(q, d, r, metric)
            return _keys(rows, cols, n_db)

        return cls(n_q, n_db, keys(radius), () if soft_radius is None else keys(soft_radius))

    @classmethod
    def from_places(cls, query_places, database_places, tolerance=5, *, soft_tolerance=None):
        """From the place of every frame along a route: database frame ``j`` is a hard
        positive of query ``i`` when ``|query_places[i] - database_places[j]| <=
        tolerance`` (the ``query_places``/``database_places`` form of the metrics).

        Parameters
        ----------
        query_places, database_places : array_like of numbers, 1-D
        tolerance : float, default=5
        soft_tolerance : float, optional
            Soft positives within it (at least ``tolerance``).

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.from_places([0, 7], [0, 2, 4, 6, 8], tolerance=1).positives(1).tolist()
        [3, 4]
        """
        tolerance, soft_tolerance = _check_radii(tolerance, soft_tolerance, "tolerance",
                                                 "soft_tolerance")
        qp = _numbers(query_places, "query_places", 1)
        dp = _numbers(database_places, "database_places", 1)
        hard = _keys(*_pairs_1d(qp, dp, tolerance), len(dp))
        soft = () if soft_tolerance is None else _keys(*_pairs_1d(qp, dp, soft_tolerance),
                                                       len(dp))
        return cls(len(qp), len(dp), hard, soft)

    @classmethod
    def _placed_queries(cls, query_places, n_database, tolerance, soft_tolerance):
        """``from_places(query_places, range(n_database), ...)`` without placing the
        database: every query's pairs are the frame numbers within its own reach, checked
        as ``from_places`` checks them (a database of 10**12 frames is not 10**12 places
        in memory, however far apart the queries lie)."""
        n_database = _check_count(n_database, "n_database")
        tolerance, soft_tolerance = _check_radii(tolerance, soft_tolerance, "tolerance",
                                                 "soft_tolerance")
        qp = _numbers(query_places, "query_places", 1)
        return cls._beside_frame_numbers(qp, len(qp), n_database, tolerance, soft_tolerance)

    @classmethod
    def _beside_frame_numbers(cls, qp, n_query, n_database, tolerance, soft_tolerance):
        """The pairs of query places ``qp`` (the first of ``n_query`` queries: those that
        can pair) with the frame numbers ``0..n_database-1`` within the (checked)
        tolerances, each query's among the frames of its own window."""
        _check_pairs(n_query, n_database)

        def keys(radius):
            rows, cols = _pairs_aligned_database(qp, n_database, radius)
            return _keys(rows, cols, n_database)

        soft = () if soft_tolerance is None else keys(soft_tolerance)
        return cls(n_query, n_database, keys(tolerance), soft)

    @classmethod
    def aligned(cls, n_query, n_database=None, tolerance=5, *, soft_tolerance=None):
        """Aligned sequences: query ``i`` shows the place of database frame ``i``, give or
        take ``tolerance`` frames (spacp's default form; the paper's tolerance is 5).

        Parameters
        ----------
        n_query : int
        n_database : int, optional
            Default ``n_query``.
        tolerance : float, default=5
        soft_tolerance : float, optional

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.aligned(20, tolerance=5).positives(0).tolist()
        [0, 1, 2, 3, 4, 5]
        """
        n_query = _check_count(n_query, "n_query")
        n_database = n_query if n_database is None else _check_count(n_database, "n_database")
        _check_pairs(n_query, n_database)
        tolerance, soft_tolerance = _check_radii(tolerance, soft_tolerance, "tolerance",
                                                 "soft_tolerance")
        # only the queries that can reach a frame are placed, and each pairs within its own
        # window: 10**12 queries (or frames) beside 40 frames (or queries) are not 10**12
        # places in memory
        reach = tolerance if soft_tolerance is None else soft_tolerance
        q_reach = n_query if reach >= n_query else min(n_query, n_database + int(reach) + 1)
        return cls._beside_frame_numbers(np.arange(q_reach, dtype=np.float64), n_query,
                                         n_database, tolerance, soft_tolerance)

    # -- what the metrics ask ----------------------------------------------------------

    def positives(self, query):
        """The hard positive database indices of one query, sorted.

        Parameters
        ----------
        query : int

        Returns
        -------
        ndarray of int

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.aligned(3, tolerance=0).positives(2).tolist()
        [2]
        """
        if isinstance(query, np.ndarray) and query.ndim == 0:
            query = query[()]  # np.array(3): the index it holds
        if isinstance(query, (bool, np.bool_)) or not isinstance(query, numbers.Integral):
            raise TypeError(f"query must be an int (a query's index), got {query!r}")
        if not -self.n_query <= query < self.n_query:
            raise IndexError(f"query {query} is outside 0..{self.n_query - 1}")
        query %= self.n_query
        lo, hi = np.searchsorted(self._hard, [query * self.n_database,
                                              (query + 1) * self.n_database])
        return self._hard[lo:hi] - query * self.n_database

    def to_matrix(self, soft=False):
        """The dense boolean ``(n_query, n_database)`` matrix of the hard positives (with
        ``soft=True``: of the ignored, soft-only pairs).

        Parameters
        ----------
        soft : bool, default=False

        Returns
        -------
        ndarray of bool

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.aligned(2, tolerance=0).to_matrix().tolist()
        [[True, False], [False, True]]
        """
        out = np.zeros(self.n_query * self.n_database, bool)
        out[self._ignore if soft else self._hard] = True
        return out.reshape(self.shape)

    def has_positive(self):
        """Which queries have at least one hard positive (the recall's denominator).

        Returns
        -------
        ndarray of bool, shape (n_query,)

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.from_lists([[1], []], 2).has_positive().tolist()
        [True, False]
        """
        out = np.zeros(self.n_query, bool)
        out[self._hard // self.n_database] = True
        return out

    def take(self, queries=None, database=None):
        """The ground truth of a subset of the queries and of the database frames (in the
        order given), as when frames are left out.

        Parameters
        ----------
        queries, database : array_like of int, optional
            Positions kept; default all.

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.aligned(5, tolerance=0).take(database=[4, 3]).positives(3).tolist()
        [1]
        """
        def mapping(keep, n, name):
            keep = np.arange(n) if keep is None else np.asarray(keep)
            if keep.ndim != 1 or keep.size == 0 or keep.dtype.kind not in "iu":
                raise ValueError(f"{name} must be a non-empty 1-D array of positions")
            if keep.min() < 0 or keep.max() >= n or len(_sorted_unique(keep)) != len(keep):
                raise ValueError(f"{name} must be distinct positions in 0..{n - 1}")
            new = np.full(n, -1, np.int64)
            new[keep] = np.arange(len(keep))
            return new, len(keep)

        new_q, n_q = mapping(queries, self.n_query, "queries")
        new_d, n_d = mapping(database, self.n_database, "database")

        def moved(keys):
            r, c = self._split(keys)
            r, c = new_q[r], new_d[c]
            ok = (r >= 0) & (c >= 0)
            return r[ok] * n_d + c[ok]

        return GroundTruth(n_q, n_d, moved(self._hard), moved(self._ignore))

    def transpose(self):
        """The same pairs with the roles swapped: ``(n_database, n_query)``, for a
        matching with the database as queries.

        Returns
        -------
        GroundTruth

        Examples
        --------
        >>> from spacp.metrics import GroundTruth
        >>> GroundTruth.from_lists([[0, 1]], 2).transpose().positives(1).tolist()
        [0]
        """
        def swapped(keys):
            r, c = self._split(keys)
            return c * self.n_query + r

        return GroundTruth(self.n_database, self.n_query, swapped(self._hard),
                           swapped(self._ignore))

    def _contains(self, keys, rows, cols):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        wanted = rows * self.n_database + cols
        if keys.size == 0:
            return np.zeros(wanted.shape, bool)
        pos = np.minimum(np.searchsorted(keys, wanted), keys.size - 1)
        return keys[pos] == wanted

    def _checked_pairs(self, rows, cols):
        rows, cols = _int_array(rows, "rows"), _int_array(cols, "cols")
        for a, n, what in ((rows, self.n_query, "rows (queries)"),
                           (cols, self.n_database, "cols (database frames)")):
            if a.size and (a.min() < 0 or a.max() >= n):
                raise IndexError(f"{what} must lie in 0..{n - 1}, got values from {a.min()} "
                                 f"to {a.max()}")
        try:
            np.broadcast(rows, cols)
        except ValueError:
            raise ValueError(f"rows and cols have shapes {rows.shape} and {cols.shape}: "
                             "expected one index pair per entry") from None
        return rows, cols

    def is_hard(self, rows, cols):
        """Whether each (``rows[i]``, ``cols[i]``) pair is a true match, as a bool array."""
        return self._contains(self._hard, *self._checked_pairs(rows, cols))

    def is_ignored(self, rows, cols):
        """Whether each (``rows[i]``, ``cols[i]``) pair is left out of the scoring."""
        return self._contains(self._ignore, *self._checked_pairs(rows, cols))

    def _split(self, keys):
        return keys // self.n_database, keys % self.n_database


def _positions(values, name, metric):
    if isinstance(values, (list, tuple)) and values and np.ndim(values[0]) == 0:
        values = np.asarray(values)
    array = np.asarray(values) if not isinstance(values, (str, bytes)) else values
    ndim = np.ndim(array) if not isinstance(array, (str, bytes)) else 0
    p = _numbers(array, name, 1 if ndim == 1 else 2)
    if p.ndim == 1:
        p = p[:, None]
    if metric == "haversine":
        if p.shape[1] != 2:
            raise ValueError(f"{name}: haversine positions are (latitude, longitude) in "
                             f"degrees, got {p.shape[1]} coordinate(s)")
        if np.abs(p[:, 0]).max() > 90 or np.abs(p[:, 1]).max() > 360:
            raise ValueError(f"{name}: a latitude outside -90..90 or a longitude outside "
                             "-360..360 degrees (are the columns swapped, or are these "
                             "metres?)")
    elif not 1 <= p.shape[1] <= 3:
        raise ValueError(f"{name} must have 1, 2 or 3 coordinates a frame, got {p.shape[1]}")
    return p


def _matrix_keys(matrix, name):
    """(n_query, n_database, keys) of a boolean matrix, dense or SciPy sparse."""
    try:
        import scipy.sparse as sp  # light: only for sparse input
    except ImportError:  # pragma: no cover - scipy is a dependency
        sp = None
    if sp is not None and sp.issparse(matrix):
        m = sp.coo_matrix(matrix)
        if m.dtype.kind not in "biuf":
            raise ValueError(f"{name} must be booleans, got dtype {m.dtype}")
        if m.shape[0] < 1 or m.shape[1] < 1:
            raise ValueError(f"{name} is empty (shape {m.shape})")
        nz = m.data != 0
        if not np.isin(m.data[nz], (1,)).all():
            raise ValueError(f"{name} must hold booleans (0 or 1), got other values")
        return m.shape[0], m.shape[1], _keys(m.row[nz], m.col[nz], m.shape[1])
    m = np.asarray(matrix)
    if m.ndim != 2:
        raise ValueError(f"{name} as a matrix must be 2-D (n_query, n_database), got shape "
                         f"{m.shape}")
    if m.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be booleans, got dtype {m.dtype}")
    if m.shape[0] < 1 or m.shape[1] < 1:
        raise ValueError(f"{name} is empty (shape {m.shape})")
    if m.dtype.kind != "b" and not np.isin(m, (0, 1)).all():
        raise ValueError(f"{name} as a matrix must hold booleans (0 or 1); for the positive "
                         "database indices of every query pass a list (or an object array) "
                         "of lists")
    rows, cols = np.nonzero(m)
    return m.shape[0], m.shape[1], _keys(rows, cols, m.shape[1])


def _list_keys(positives, n_database, name):
    """(n_query, keys) of the positive database indices of every query."""
    if isinstance(positives, (str, bytes)) or not hasattr(positives, "__len__"):
        raise ValueError(f"{name} must be a list (one entry per query) of positive "
                         f"database indices, got {type(positives).__name__}")
    n_q = len(positives)
    if n_q == 0:
        raise ValueError(f"{name} lists no query")
    per_query = []
    for i in range(n_q):
        p = positives[i]
        if isinstance(p, (str, bytes)):
            raise ValueError(f"{name}[{i}] must be database indices, got the string {p!r}")
        try:
            p = np.asarray(p)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{name}[{i}] is not a list of database indices ({exc})") from None
        if p.ndim > 1 or (p.size and p.dtype.kind not in "iu"):
            raise ValueError(f"{name}[{i}] must be a list of integer database indices, got "
                             f"{p.dtype} of shape {p.shape}")
        p = p.astype(np.int64).ravel()
        if p.size and (p.min() < 0 or p.max() >= n_database):
            bad = int(p[(p < 0) | (p >= n_database)][0])
            raise ValueError(f"{name}[{i}] holds the database index {bad}, outside "
                             f"0..{n_database - 1}")
        per_query.append(p)
    counts = np.array([len(p) for p in per_query])
    rows = np.repeat(np.arange(n_q), counts)
    cols = np.concatenate(per_query) if counts.sum() else np.zeros(0, np.int64)
    return n_q, _keys(rows, cols, n_database)


def resolve(n_query, n_database, ground_truth=None, ground_truth_soft=None, *, tolerance=5,
            query_places=None, database_places=None, soft_tolerance=None):
    """The one :class:`GroundTruth` of a metric call, from whichever form it was given in
    (validated here for every metric). ``n_database`` may be None where the scores do not
    tell it (the index form): the ground truth must then say it."""
    if ground_truth is None:
        if ground_truth_soft is not None:
            raise ValueError("ground_truth_soft needs ground_truth (the hard positives)")
        if database_places is None and n_database is None:
            raise ValueError("the database's size is unknown: give database_places, "
                             "n_database or ground_truth (the candidate indices do not "
                             "tell how many database frames there are)")
        check_radius(tolerance, "tolerance")
        if query_places is None and database_places is None:  # aligned: no place arrays
            gt = GroundTruth.aligned(n_query, n_database, tolerance,
                                     soft_tolerance=soft_tolerance)
        elif database_places is None:  # the database aligned, the queries placed
            gt = GroundTruth._placed_queries(query_places, n_database, tolerance,
                                             soft_tolerance)
        else:
            qp = np.arange(n_query) if query_places is None else query_places
            gt = GroundTruth.from_places(qp, database_places, tolerance,
                                         soft_tolerance=soft_tolerance)
        if gt.n_query != n_query:
            raise ValueError(f"query_places must have {n_query} entries, got {gt.n_query}")
        if n_database is not None and gt.n_database != n_database:
            raise ValueError(f"database_places must have {n_database} entries, got "
                             f"{gt.n_database}")
        return gt
    if query_places is not None or database_places is not None:
        raise ValueError("give the ground truth either as ground_truth= or as "
                         "query_places/database_places, not both")
    if isinstance(ground_truth, GroundTruth):
        if ground_truth_soft is not None:
            raise ValueError("ground_truth is a GroundTruth: give its soft positives when "
                             "building it, not as ground_truth_soft")
        gt = ground_truth
    elif _is_matrix(ground_truth):
        gt = GroundTruth.from_matrix(ground_truth, ground_truth_soft)
    else:
        if n_database is None:
            raise ValueError("ground_truth as lists of positive indices does not tell the "
                             "database's size: give n_database (or a GroundTruth)")
        if ground_truth_soft is not None and _is_matrix(ground_truth_soft):
            hard = GroundTruth.from_lists(ground_truth, n_database)
            soft = GroundTruth.from_matrix(ground_truth_soft)
            if soft.shape != hard.shape:
                raise ValueError(f"ground_truth_soft has shape {soft.shape} but "
                                 f"ground_truth {hard.shape}")
            gt = GroundTruth(hard.n_query, hard.n_database, hard._hard, soft._hard)
        else:
            gt = GroundTruth.from_lists(ground_truth, n_database, ground_truth_soft)
    if gt.n_query != n_query or (n_database is not None and gt.n_database != n_database):
        want = f"({n_query}, {n_database})" if n_database is not None else f"{n_query} queries"
        hint = (" (transposed? the ground truth is (n_query, n_database), as the scores)"
                if n_database is not None and gt.shape == (n_database, n_query) else "")
        raise ValueError(f"ground_truth describes {gt.shape} (query, database) pairs but the "
                         f"scores are {want}" + hint)
    return gt


def _is_matrix(value):
    """A NumPy (non-object) 2-D array or a SciPy sparse matrix; lists are positives."""
    try:
        import scipy.sparse as sp  # light: only for sparse input

        if sp.issparse(value):
            return True
    except ImportError:  # pragma: no cover
        pass
    return isinstance(value, np.ndarray) and value.dtype != object and value.ndim == 2
