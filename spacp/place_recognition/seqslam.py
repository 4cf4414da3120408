"""SeqSLAM as OpenSeqSLAM (Sünderhauf 2013) computes it, every quirk included.

Reference section 1.2 and decisions 1 and 9:

- preprocessing: MATLAB ``rgb2gray`` rounded to uint8, a thumbnail of ``image_size`` (area
  interpolation; skipped when the image already has that size, as OpenSeqSLAM's DO_RESIZE=0
  on the 64x32 Nordland frames), patch normalisation of 8x8 blocks to ``127 + round(z)``
  (z-score with ddof=1; a flat block becomes 0; leftover rows and columns unnormalised);
- difference matrix ``D[i, j] = sum |ref_i - query_j| / n_ref`` (divided by the number of
  reference images, as OpenSeqSLAM does);
- local contrast enhancement along the reference axis (``enhance="database"``; the query
  axis, or both averaged, are options), windows of ``contrast_window + 1``
  rows clipped at the ends, ``(D - mean) / std(ddof=1)``, then the global minimum subtracted;
  a window without spread gives 0 / 0 = NaN, which, as MATLAB's ``min`` ignores NaN, counts
  as +inf in every minimum;
- ``ds`` made even, trajectories centred on the query over ``ds + 1`` frames, the velocity
  set ``vmin * ds + k (k = 0, 1, ...) <= vmax * ds`` divided by ds, offsets
  ``floor(t * v)``, a row of +inf past the end of the database;
- the best start ``s*`` (first minimum), the second best outside ``s* +- match_window / 2``
  (11 entries for the default 10), the ratio ``best / second`` (smaller is better; 0 when
  everything outside is +inf) and the match ``s* + ds / 2``.
"""

import tempfile
import warnings

import numpy as np
from joblib import Parallel, delayed
from sklearn import get_config
from sklearn.utils._param_validation import StrOptions
from sklearn.utils.validation import check_is_fitted

from .._io import check_image_pixels
from .._parallel import n_threads
from .._pixels import to_uint8
from .._preprocess import patch_normalise, thumbnail, to_grey_uint8
from .._validation import N_JOBS_CONSTRAINT, IntInterval, RealInterval, check_size
from . import _seqslam_kernels as _kernels
from .base import Matches, PlaceMatcher

__all__ = ["SeqSLAM", "velocity_offsets"]


def _working_memory():
    """scikit-learn's ``working_memory`` (MiB, ``sklearn.config_context``) in bytes: the
    difference and enhanced matrices are held whole up to it, and streamed beyond it."""
    return get_config()["working_memory"] * 2**20


# SeqSLAM's sums of absolute differences are integers, and exact: the kernel sums uint8
# features in float32, whose integers are exact below 2**24. One call's sums stay there for
# thumbnails of up to _EXACT_PIXELS pixels (a database row's sum plus a query's, 510 a
# pixel); larger ones are summed in runs of that many pixels, added in float64. A sum of
# absolute differences itself (255 a pixel) fits float32 up to _FLOAT32_PIXELS pixels: the
# matrices of larger thumbnails are kept in float64 (_sad_dtype).
_EXACT_PIXELS = 2**24 // 510
_FLOAT32_PIXELS = 2**24 // 255


def _sad_dtype(n_pixels):
    """The dtype that holds every sum of absolute differences of ``n_pixels`` uint8
    features exactly: float32 (half the memory) up to ``_FLOAT32_PIXELS``, else float64."""
    return np.float32 if n_pixels <= _FLOAT32_PIXELS else np.float64


def _ready(DDp, n_ref, lo):
    """An enhanced block ready for the trajectory sums, in place: ``lo`` subtracted (0: it
    already was), NaN as +inf (decision 9), and the rows past the database +inf."""
    DD = DDp[:n_ref]
    if lo:
        DD -= lo
    np.copyto(DD, np.inf, where=np.isnan(DD))
    DDp[n_ref:] = np.inf


def _run32(features):
    """uint8 features (a run of at most ``_EXACT_PIXELS`` pixels) as a C-contiguous
    float32 array, and their row sums (exact integers)."""
    X = np.ascontiguousarray(features, dtype=np.float32)
    return X, X.sum(axis=1, dtype=np.float64).astype(np.float32)


_MAX_OFFSETS = 2**27  # 1 GiB of int64 trajectory offsets: OpenSeqSLAM's are 55 numbers


#: the fastest velocity searched, in database frames per query frame (OpenSeqSLAM's
#: 0.8-1.2): the trajectories' offsets and the rows padded below the database for them
#: grow with it, and from about 1e18 they overflowed int64 into reads outside the matrix
MAX_VELOCITY = 1000.0


def _velocity_range(ds, vmin, vmax):
    """OpenSeqSLAM's even ``ds``, its smallest move ``vmin * ds`` and the number of moves
    (MATLAB's colon ``vmin*ds : vmax*ds``), counted without making them."""
    ds = int(ds) + int(ds) % 2
    move_min, move_max = vmin * ds, vmax * ds
    if not (np.isfinite(move_min) and np.isfinite(move_max)):
        raise ValueError(f"vmin={vmin!r} and vmax={vmax!r} must be finite velocities")
    if not 0 < vmin <= MAX_VELOCITY or not 0 < vmax <= MAX_VELOCITY:
        raise ValueError(f"vmin={vmin!r} and vmax={vmax!r} must be velocities above 0 and at "
                         f"most {MAX_VELOCITY:g} database frames per query frame")
    return ds, move_min, int(np.floor(move_max - move_min + 1e-10)) + 1


def _shortest_database(matcher, centred=True):
    """The even ``ds`` and the fewest database frames a trajectory start can score in:
    the slowest trajectory's frames and, ``centred``, a start whose reported frame
    (``start + ds/2``, OpenSeqSLAM's) lies in the database. A database of ``n_ref`` frames
    has ``n_ref - shortest + 1`` such starts."""
    ds, _, offs = velocity_offsets(matcher.ds, matcher.vmin, matcher.vmax)
    shortest = int(offs[:, -1].min()) + 1
    return ds, (max(shortest, ds // 2 + 1) if centred else shortest)


def _scoring_starts(matcher, n_ref, centred=True):
    """``(ds, n_starts, bound)``: the even ds, the trajectory starts of a database of
    ``n_ref`` frames that can score, and the match window below which every start has a
    start outside the window (a second best for every query)."""
    ds, shortest = _shortest_database(matcher, centred)
    n_starts = n_ref - shortest + 1
    # a window of 2 * half + 1 starts leaves every start one outside below n_starts
    return ds, n_starts, 2 * ((n_starts - 2) // 2) + 2


def _window_covers_database(matcher, n_ref):
    """Why the match window is too wide for ``n_ref`` database frames (an error: it
    leaves no frame for a second best), or None."""
    if matcher.match_window + 1 < n_ref:
        return None
    return (f"match_window={matcher.match_window} excludes {matcher.match_window + 1} frames "
            f"around a match, but the database has {n_ref}: no query would have a second "
            "best (every ratio 0, the most confident score); use match_window < n_database - 1")


def _no_second_best(matcher, n_ref, centred=True):
    """Why no query can have a second best, or None: the starts that can score all lie
    within the match window of any of them, so every ratio would be 0, the most confident
    score. A database with no such start is the too-short reason's."""
    ds, n_starts, bound = _scoring_starts(matcher, n_ref, centred)
    half = matcher.match_window // 2
    if not 1 <= n_starts <= half + 1:
        return None
    odd = "" if ds == matcher.ds else f" (raised to {ds})"
    way = (f"use match_window < {bound} or a longer database" if n_starts > 1
           else "use a longer database")
    return (f"match_window={matcher.match_window} excludes {half} trajectory starts either "
            f"side of a match, but only {n_starts} of the database's {n_ref} frames can "
            f"start a trajectory of ds={matcher.ds}{odd} (vmin={matcher.vmin:g}): no query would "
            f"have a second best (every ratio 0, the most confident score), so none is "
            f"matched; {way}")


def _lonely_queries(matcher, what, n_ref, centred=True):
    """The warning for queries whose best start has no other start with a finite score
    outside the match window: their ratio would be 0, the most confident score, so they
    are not matched. ``what``: who, with the verb ("3 queries have", "query 7 has"). The
    cause named is the window when it holds every start that can score but one (a
    database a few starts longer than the window), else the starts outside it scoring
    +inf (an enhancement undefined where the database's frames do not change)."""
    _, n_starts, bound = _scoring_starts(matcher, n_ref, centred)
    half = matcher.match_window // 2
    if matcher.match_window >= bound:
        return (f"{what} no second best: match_window={matcher.match_window} excludes "
                f"{half} trajectory starts either side of a match, and every other of the "
                f"{n_starts} starts that can score lies within it (the ratio would be 0, "
                f"the most confident score): no match is reported; use match_window < "
                f"{bound} (a second best for every query) or a longer database")
    return (f"{what} no second best: every trajectory start more than {half} from the "
            f"best scores +inf (the contrast enhancement is undefined where the database's "
            f"frames, or the queries', do not change: a station stop, a flat stretch), so "
            f"the ratio would be 0, the most confident score: no match is reported")


def velocity_offsets(ds, vmin=0.8, vmax=1.2):
    """OpenSeqSLAM's trajectories: the (even) ds, the velocities and the row offsets.

    Parameters
    ----------
    ds : int
        Sequence length; odd values are raised by one, as OpenSeqSLAM does.
    vmin, vmax : float
        Above 0, at most 1,000.

    Returns
    -------
    ds : int
    velocities : ndarray of float, shape (n_v,)
    offsets : ndarray of int, shape (n_v, ds + 1)
        ``floor(t * v)`` for t = 0..ds.

    Examples
    --------
    >>> from spacp.place_recognition.seqslam import velocity_offsets
    >>> ds, v, offs = velocity_offsets(4)
    >>> ds, v.tolist(), offs.tolist()
    (4, [0.8, 1.05], [[0, 0, 1, 2, 3], [0, 1, 2, 3, 4]])
    """
    ds, move_min, n = _velocity_range(ds, vmin, vmax)
    if n * (ds + 1) > _MAX_OFFSETS:  # counted before they are made
        raise ValueError(f"ds={ds}, vmin={vmin:g} and vmax={vmax:g} make {n:,} velocities of "
                         f"{ds + 1} frames: {8 * n * (ds + 1) / 2**30:,.1f} GiB of trajectory "
                         f"offsets, past the {8 * _MAX_OFFSETS / 2**30:g} GiB spacp makes "
                         "(OpenSeqSLAM's: ds=10, vmin=0.8, vmax=1.2, 5 velocities)")
    moves = move_min + np.arange(n)
    v = moves / ds
    offsets = np.floor(np.arange(ds + 1)[None, :] * v[:, None]).astype(np.int64)
    return ds, v, offsets


class SeqSLAM(PlaceMatcher):
    """Sequence-based place recognition, faithful to OpenSeqSLAM by default.

    Parameters
    ----------
    image_size : (int, int), default=(32, 64)
        Thumbnail (height, width).
    patch_size : int, default=8
        Side of the normalisation blocks.
    ds : int, default=10
        Sequence length (raised to even).
    vmin, vmax : float, default=0.8, 1.2
        Velocity range of the trajectories, in database frames per query frame (above 0,
        at most 1,000).
    contrast_window : int, default=10
        Local contrast enhancement window (R; R + 1 rows). At least 2: a window of one
        row has no spread to normalise by.
    enhance : {"database", "queries", "both"}, default="database"
        The axis of the local contrast enhancement. ``"database"`` is OpenSeqSLAM's: every
        entry ``D[i, j]`` normalised over the database frames ``i - R/2 .. i + R/2``.
        ``"queries"`` normalises it over the queries ``j - R/2 .. j + R/2`` instead (the
        entry's own sequence: what a predicted sequence needs, whose images are smoother
        than the real database's; for a stream it needs the next R/2 queries, no more than
        the trajectories' ds/2 at the defaults). ``"both"`` averages the two.
    match_window : int, default=10
        Exclusion window around the best match for the second best (R_window; R + 1 rows);
        it must leave database frames outside it (``match_window + 1 < n_database``), or no
        query has a second best and every ratio would be 0, the most confident score. A
        database whose scoring starts (the slowest trajectory in it, its centre ``s +
        ds / 2`` a frame of it) all lie within one window warns and matches nothing.
    chunk_size : int, default=512
        Queries processed at once. When the whole difference and enhanced matrices
        (12 bytes an entry, 16 for thumbnails of over 65,793 pixels) exceed
        scikit-learn's ``working_memory`` (1 GiB by default,
        ``sklearn.config_context(working_memory=MiB)``) and ``enhance="database"``, the
        queries are streamed in chunks of this size: memory O(database x chunk_size), the
        differences kept in an anonymous temporary file of 4 bytes an entry (8 for
        thumbnails of over 65,793 pixels; ``TMPDIR`` chooses where; computed twice without
        room for it), matches and scores identical.
    n_jobs : int or None
        Threads for the difference matrix, the enhancement and the trajectory search (the
        compiled kernels release the GIL and write into shared arrays, so they always run
        in threads of this process, whatever joblib backend is active); features of a lazy
        database are computed in joblib workers.

    Notes
    -----
    ``predict`` gives ``Matches`` whose ``score`` is ``-ratio`` (higher = better), so the
    precision-recall sweep over it is OpenSeqSLAM's sweep over ``ratio <= threshold``;
    queries in the first and last ds/2 frames have no candidate. ``decision_function``
    gives ``-score[s]`` of the best trajectory starting at database frame ``s``, placed at
    ``s + ds / 2`` (NaN where no trajectory is centred). :meth:`difference_matrix` and
    :meth:`enhanced_matrix` expose the intermediate matrices (database x queries).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import SeqSLAM
    >>> rng = np.random.default_rng(0)
    >>> frames = rng.integers(0, 256, (40, 32, 64), dtype=np.uint8)
    >>> noisy = np.clip(frames + rng.integers(-20, 20, frames.shape), 0, 255).astype(np.uint8)
    >>> m = SeqSLAM(ds=4).fit(list(frames)).predict(list(noisy))
    >>> bool((m.index[2:-2] == np.arange(2, 38)).all()), m.n_candidates
    (True, 36)
    """

    _spacp_state = PlaceMatcher._database_state("uint8")  # docs/model-format.md

    _parameter_constraints = {
        "image_size": [tuple, list],
        "patch_size": [IntInterval(1, None, closed="left")],
        "ds": [IntInterval(1, None, closed="left")],
        "vmin": [RealInterval(0, MAX_VELOCITY, closed="right")],
        "vmax": [RealInterval(0, MAX_VELOCITY, closed="right")],
        # a window of one row has no spread: every entry would be 0 / 0
        "contrast_window": [IntInterval(2, None, closed="left")],
        "match_window": [IntInterval(0, None, closed="left")],
        "chunk_size": [IntInterval(1, None, closed="left")],
        "enhance": [StrOptions({"database", "queries", "both"})],
        "n_jobs": N_JOBS_CONSTRAINT,
    }

    def __init__(self, image_size=(32, 64), patch_size=8, ds=10, vmin=0.8, vmax=1.2,
                 contrast_window=10, match_window=10, chunk_size=512, enhance="database",
                 n_jobs=None):
        self.image_size = image_size
        self.patch_size = patch_size
        self.ds = ds
        self.vmin = vmin
        self.vmax = vmax
        self.contrast_window = contrast_window
        self.match_window = match_window
        self.chunk_size = chunk_size
        self.enhance = enhance
        self.n_jobs = n_jobs

    _feature_parameters = ("image_size", "patch_size")

    def _thumbnail_size(self):
        """``image_size`` checked: two positive ints, and no more pixels than an image may
        have (``SPACP_MAX_IMAGE_PIXELS``), before any thumbnail is made."""
        h, w = check_size(self.image_size, "image_size")
        check_image_pixels(w, h, f"image_size={self.image_size!r}")
        return h, w

    def _feature_columns(self):
        h, w = self._thumbnail_size()
        return h * w

    def _features(self, images):
        if self.vmax < self.vmin:
            raise ValueError(f"vmax={self.vmax} is below vmin={self.vmin}")
        size = self._thumbnail_size()
        if all(im.shape[:2] == size for im in images) and len({im.shape for im in images}) == 1:
            stack = np.stack([to_uint8(im) for im in images])  # no resizing: one vectorised pass
            if stack.ndim == 4 and stack.shape[-1] == 1:
                stack = stack[..., 0]
            thumbs = stack if stack.ndim == 3 else to_grey_uint8(stack)
        else:
            thumbs = np.stack([thumbnail(to_uint8(im), size) for im in images])
        return patch_normalise(thumbs, self.patch_size).reshape(len(images), -1)

    def fit(self, X, y=None):
        """Store the database (at least two frames: the contrast enhancement normalises
        every entry over a window of database frames).

        Parameters
        ----------
        X : list of images
            The database (reference) images, in route order.
        y : ignored

        Returns
        -------
        self
        """
        super().fit(X, y)
        if self.n_database_ < 2:
            raise ValueError(f"SeqSLAM needs a database of at least 2 frames, got "
                             f"{self.n_database_}: one row has no spread to enhance")
        return self

    def _too_short(self, n_q, n_ref):
        """Why no query of ``n_q`` can have a match against ``n_ref`` database frames (the
        sequences are shorter than a trajectory), or None."""
        ds, shortest = _shortest_database(self)
        if n_q < ds + 1 or n_ref < shortest:
            odd = "" if ds == self.ds else f" (raised to {ds}, as OpenSeqSLAM does)"
            return (f"ds={self.ds}{odd} needs trajectories over {ds + 1} queries and at least "
                    f"{shortest} database frames, but there are {n_q} queries and {n_ref} "
                    f"database frames: no query has a match")
        return None

    def _window_reason(self, n_ref):
        """Why the match window leaves no query a second best against ``n_ref`` database
        frames (wider than the database, or every scoring start within it), or None."""
        return _window_covers_database(self, n_ref) or _no_second_best(self, n_ref)

    def _feasible(self, n_q):
        """False, with a warning naming the setting, when no query can have a match (the
        sequences are shorter than a trajectory); a ValueError for a match window that
        leaves no second best, which would make every match look certain."""
        n_ref = len(self.database_features_)
        wide = _window_covers_database(self, n_ref)
        if wide:
            raise ValueError(wide)
        if self.enhance != "database" and n_q < 2:
            raise ValueError(f"enhance={self.enhance!r} normalises along the queries, which "
                             f"needs at least 2 queries, got {n_q}")
        short = self._too_short(n_q, n_ref)
        if short:
            warnings.warn(short, UserWarning, stacklevel=4)
            return False
        return True

    # ------------------------------------------------------------------ the matrices
    def _column_blocks(self, n):
        """Column ranges, one per thread."""
        step = max(32, -(-n // n_threads(self.n_jobs)))
        return [(s, min(n, s + step)) for s in range(0, n, step)]

    def _by_columns(self, kernel, n_columns, *args):
        """kernel(*args, j0, j1) for column ranges, in threads (the compiled kernels release
        the GIL and write disjoint columns of their output in place)."""
        blocks = self._column_blocks(n_columns)
        if len(blocks) <= 1:
            kernel(*args, 0, n_columns)
        else:
            # shared memory, not a hint: a process backend (Dask's, say) would lose the writes
            Parallel(n_jobs=len(blocks), require="sharedmem")(
                delayed(kernel)(*args, j0, j1) for j0, j1 in blocks)

    def _database32(self):
        """The database as float32 and its row sums (exact integers), for the SAD kernel:
        one ``(R, row sums)`` a run of at most ``_EXACT_PIXELS`` pixels."""
        R = self.database_features_
        return [_run32(R[:, k:k + _EXACT_PIXELS])
                for k in range(0, max(R.shape[1], 1), _EXACT_PIXELS)]

    def _sad_dtype(self):
        """The dtype of the database's sums of absolute differences (:func:`_sad_dtype`)."""
        return _sad_dtype(self.database_features_.shape[1])

    def _difference(self, queries, scale=None, dtype=np.float64, database=None):
        """The sums of absolute differences of the database and ``queries`` times
        ``scale`` (default 1 / the database's length: OpenSeqSLAM's D), in ``dtype``
        (float32 only where every sum fits it, :func:`_sad_dtype`)."""
        runs = self._database32() if database is None else database
        queries = np.asarray(queries)
        n_ref, n_q = len(runs[0][0]), len(queries)
        scale = 1.0 / n_ref if scale is None else scale
        if scale == 1.0:  # the sums themselves: never in a dtype that would round them
            dtype = np.promote_types(dtype, self._sad_dtype())
        D = np.empty((n_ref, n_q), dtype)
        if len(runs) == 1:
            R, sr = runs[0]
            Q, sq = _run32(queries)
            self._by_columns(_kernels.sad, n_q, R, Q, sr, sq, D, scale)
            return D
        # every run's sums exact in float32, their total in float64 (D itself if float64)
        total = D if D.dtype == np.float64 else np.empty((n_ref, n_q))
        total[:] = 0.0
        part = np.empty((n_ref, n_q), np.float32)
        k = 0
        for R, sr in runs:
            Q, sq = _run32(queries[:, k:k + R.shape[1]])
            k += R.shape[1]
            self._by_columns(_kernels.sad, n_q, R, Q, sr, sq, part, 1.0)
            total += part
        del part
        if scale != 1.0:
            total *= scale
        if total is not D:  # float32: exact (the sums fit it, or scale rounds them anyway)
            D[:] = total
        return D

    def difference_matrix(self, X):
        """OpenSeqSLAM's difference matrix D of the queries (database x queries).

        Parameters
        ----------
        X : list of images

        Returns
        -------
        ndarray of float64, shape (n_database, n_query)
        """
        check_is_fitted(self, "database_features_")
        return self._difference(self.transform(X))  # transform checks the feature settings

    def enhanced_matrix(self, X):
        """The contrast-enhanced matrix DD (global minimum subtracted; NaN kept).

        Parameters
        ----------
        X : list of images

        Returns
        -------
        ndarray of float64, shape (n_database, n_query)
        """
        check_is_fitted(self, "database_features_")
        return self._enhanced(self.transform(X))

    def _enhanced(self, query_features, pad=0):
        """The enhanced matrix, global minimum subtracted (NaN kept), with ``pad`` rows left
        empty below it. Memory: the SAD matrix as float32 (exact integers; float64 for
        thumbnails too large for that, :func:`_sad_dtype`) until the float64 enhanced
        matrix replaces it."""
        sad = self._difference(query_features, scale=1.0, dtype=self._sad_dtype())
        n_ref, n_q = sad.shape
        DDp = np.empty((n_ref + pad, n_q))
        half = self.contrast_window // 2
        # the enhancement is invariant to D's scale: D = SAD / n_ref gives the same DD
        if self.enhance in ("database", "both"):  # OpenSeqSLAM: along the database
            self._by_columns(_kernels.enhance, n_q, sad, half, DDp[:n_ref])
        if self.enhance in ("queries", "both"):  # along the queries: the transposed problem
            along = np.empty((n_q, n_ref))
            self._by_columns(_kernels.enhance, n_ref, np.ascontiguousarray(sad.T), half, along)
            if self.enhance == "both":
                DDp[:n_ref] += along.T
                DDp[:n_ref] *= 0.5
            else:
                DDp[:n_ref] = along.T
            del along
        del sad
        lo = np.fmin.reduce(DDp[:n_ref], axis=None)  # the minimum ignoring NaN, no copy
        if not np.isnan(lo):
            DDp[:n_ref] -= lo
        return DDp

    # --------------------------------------------------------------------- matching
    def _search(self, query_features):
        """Yield (first query, start scores of a chunk of queries (n_ref, chunk)), and ds.

        The enhanced matrix with +inf rows past the end (NaN counts as +inf, decision 9);
        scores only per chunk of queries.
        """
        query_features = self._check_query_features(query_features)
        feasible = self._feasible(len(query_features))
        ds, _, offs = velocity_offsets(self.ds, self.vmin, self.vmax)
        h = ds // 2
        n_ref, n_q = len(self.database_features_), len(query_features)
        if not feasible:
            return iter(()), ds, n_ref, n_q
        pad = int(offs.max()) + 1
        entry = 8 + np.dtype(self._sad_dtype()).itemsize  # the enhanced matrix, the SAD's
        if self.enhance != "database" or (n_ref + pad) * n_q * entry <= _working_memory():
            chunks = self._chunks_in_memory(query_features, offs, h, pad)
        else:
            chunks = self._chunks_streamed(query_features, offs, h, pad)
        return chunks, ds, n_ref, n_q

    def _chunks_in_memory(self, query_features, offs, h, pad):
        """The start scores of the queries, chunk by chunk, from the whole enhanced matrix."""
        n_ref, n_q = len(self.database_features_), len(query_features)
        DDp = self._enhanced(query_features, pad=pad)
        _ready(DDp, n_ref, 0.0)
        for c0 in range(h, n_q - h, self.chunk_size):  # queries c0..c1-1, contiguous
            c1 = min(n_q - h, c0 + self.chunk_size)
            best = np.empty((n_ref, c1 - c0))
            self._by_columns(_kernels.trajectories, c1 - c0, DDp, offs, c0 - h, best)
            yield c0, best

    def _chunks_streamed(self, query_features, offs, h, pad):
        """The same scores, bit for bit, in memory O(database x chunk_size): the enhancement
        along the database needs only a query's own column, a trajectory ``ds + 1`` columns.
        Two passes over the queries: the first computes the differences chunk by chunk,
        keeps them in an anonymous temporary file (exact integers, 4 bytes an entry, 8
        past ``_FLOAT32_PIXELS`` pixels a thumbnail; the file has no name and is gone
        when the search ends, even if the process is killed)
        and finds the global minimum of the enhanced matrix, which is subtracted before the
        trajectory sums (not shift-invariant in floating point); the second reads every
        chunk back with ``ds`` columns of margin, enhances it again and searches its
        trajectories. Without room for the file the differences are computed twice."""
        n_ref, n_q, step = len(self.database_features_), len(query_features), self.chunk_size
        database = self._database32()  # once, for every chunk
        dtype = self._sad_dtype()
        size = np.dtype(dtype).itemsize

        def difference(a, b):  # the sums of absolute differences of queries a..b-1
            return self._difference(query_features[a:b], 1.0, dtype, database)

        def enhanced(blocks, width):  # columns side by side, pad rows left empty below
            out = np.empty((n_ref + pad, width))
            j = 0
            for sad in blocks:
                self._by_columns(_kernels.enhance, sad.shape[1], sad,
                                 self.contrast_window // 2, out[:n_ref, j:j + sad.shape[1]])
                j += sad.shape[1]
            return out

        starts = list(range(0, n_q, step))
        with tempfile.TemporaryFile(prefix=".spacp-tmp-", suffix="-seqslam.tmp") as store:
            lo, stored = np.nan, True
            for a in starts:  # chunk k of the differences at byte k * step * n_ref * size
                sad = difference(a, min(n_q, a + step))
                if stored:
                    try:
                        store.seek(a * n_ref * size)
                        store.write(sad.data)
                    except OSError:  # no room: compute them again in the second pass
                        stored = False
                lo = np.fmin(lo, np.fmin.reduce(enhanced([sad], sad.shape[1])[:n_ref],
                                                axis=None))
            del sad

            def chunk(k):  # the differences of chunk k, read back or computed again
                a, b = starts[k], min(n_q, starts[k] + step)
                if not stored:
                    return difference(a, b)
                store.seek(a * n_ref * size)
                return np.fromfile(store, dtype, (b - a) * n_ref).reshape(n_ref, b - a)

            held = {}  # the chunks read and still needed

            def columns(a, b):  # the differences of queries a..b-1, as blocks side by side
                first, last = a // step, (b - 1) // step
                for k in [k for k in held if k < first]:
                    del held[k]
                blocks = []
                for k in range(first, last + 1):
                    if k not in held:
                        held[k] = chunk(k)
                    blocks.append(held[k][:, max(a, starts[k]) - starts[k]:
                                          min(b, starts[k] + step) - starts[k]])
                return blocks

            for c0 in range(h, n_q - h, step):
                c1 = min(n_q - h, c0 + step)
                DDp = enhanced(columns(c0 - h, c1 + h), c1 - c0 + 2 * h)
                _ready(DDp, n_ref, 0.0 if np.isnan(lo) else lo)
                best = np.empty((n_ref, c1 - c0))
                self._by_columns(_kernels.trajectories, c1 - c0, DDp, offs, 0, best)
                yield c0, best

    def match(self, query_features):
        """Matches from precomputed query features (see :meth:`~spacp.place_recognition.PlaceMatcher.predict`)."""
        chunks, ds, n_ref, n_q = self._search(query_features)
        h, half = ds // 2, self.match_window // 2
        index = np.full(n_q, -1, dtype=np.int64)
        score = np.full(n_q, np.nan)
        alone = _no_second_best(self, n_ref)  # the ratio's; the similarities stand
        if alone:
            warnings.warn(alone, UserWarning, stacklevel=3)
            return Matches(index, score)
        n_lonely = 0
        for c0, S in chunks:
            # only the starts whose reported frame, start + ds/2, is a database frame (as
            # similarity's): a slow trajectory (vmin * ds < ds/2) can start later, and
            # OpenSeqSLAM reports it past the database's end; at vmin >= 0.5 those starts
            # score +inf, so nothing changes
            S = S[:n_ref - h]
            m = S.shape[1]
            cols = np.arange(m)
            # the first minimum (as MATLAB's min) and the best outside the match window
            best, best_val, second = np.empty(m, np.int64), np.empty(m), np.empty(m)
            self._by_columns(_kernels.best_two, m, S, half, best, best_val, second)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = best_val / second
            # no scoring start outside the window: no second best, no ratio (it was 0,
            # the most confident score)
            n_lonely += int((np.isfinite(best_val) & np.isinf(second)).sum())
            ok = np.isfinite(best_val) & np.isfinite(second) & ~np.isnan(ratio)
            index[c0 + cols[ok]] = best[ok] + h
            score[c0 + cols[ok]] = -ratio[ok]
        if n_lonely:
            what = "1 query has" if n_lonely == 1 else f"{n_lonely} queries have"
            warnings.warn(_lonely_queries(self, what, n_ref), UserWarning, stacklevel=3)
        return Matches(index, score)

    def similarity(self, query_features):
        """``-score`` of the best trajectory starting at every database frame, placed at its
        centre ``s + ds / 2``: (n_query, n_database), NaN where undefined."""
        chunks, ds, n_ref, n_q = self._search(query_features)
        h = ds // 2
        S = np.full((n_q, n_ref), np.nan)
        for c0, block in chunks:
            S[c0:c0 + block.shape[1], h:] = -block[: n_ref - h].T
        S[np.isinf(S)] = np.nan
        return S
