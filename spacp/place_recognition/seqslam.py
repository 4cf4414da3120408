"""SeqSLAM as OpenSeqSLAM (Sünderhauf 2013) computes it, every quirk included.

Reference section 1.2 and decisions 1 and 9:

- preprocessing: MATLAB ``rgb2gray`` rounded to uint8, a thumbnail of ``image_size`` (area
  interpolation; skipped when the image already has that size, as OpenSeqSLAM's DO_RESIZE=0
  on the 64x32 Nordland frames), patch normalisation of 8x8 blocks to ``127 + round(z)``
  (z-score with ddof=1; a flat block becomes 0; leftover rows and columns unnormalised);
- difference matrix ``D[i, j] = sum |ref_i - query_j| / n_ref`` (divided by the number of
  reference images, as OpenSeqSLAM does);
- local contrast enhancement along the reference axis, windows of ``contrast_window + 1``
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

import numbers

import numpy as np
from joblib import Parallel, delayed, effective_n_jobs
from numba import njit
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted

from .._validation import check_images
from ._preprocess import patch_normalise, thumbnail, to_grey_uint8
from .base import Matches, PlaceMatcher

__all__ = ["SeqSLAM", "velocity_offsets"]


def velocity_offsets(ds, vmin=0.8, vmax=1.2):
    """OpenSeqSLAM's trajectories: the (even) ds, the velocities and the row offsets.

    Parameters
    ----------
    ds : int
        Sequence length; odd values are raised by one, as OpenSeqSLAM does.
    vmin, vmax : float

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
    ds = int(ds) + int(ds) % 2
    move_min, move_max = vmin * ds, vmax * ds
    n = int(np.floor(move_max - move_min + 1e-10)) + 1  # MATLAB's colon a:b
    moves = move_min + np.arange(n)
    v = moves / ds
    offsets = np.floor(np.arange(ds + 1)[None, :] * v[:, None]).astype(np.int64)
    return ds, v, offsets


@njit(cache=True, nogil=True, fastmath=True)
def _sad(R, Q, out, scale):
    """out[i, j] = sum_k |R[i, k] - Q[j, k]| * scale, for float32 copies of uint8 images
    (every partial sum is an integer below 2**24: exact in float32, in any order). Queries
    in blocks of 32 and database rows four at a time, so that each value loaded is used
    several times and four sums run side by side."""
    n_q, n_r, p = Q.shape[0], R.shape[0], R.shape[1]
    top = n_r - n_r % 4
    for j0 in range(0, n_q, 32):
        j1 = min(n_q, j0 + 32)
        for i in range(0, top, 4):
            for j in range(j0, j1):
                a0 = np.float32(0.0)
                a1 = np.float32(0.0)
                a2 = np.float32(0.0)
                a3 = np.float32(0.0)
                for k in range(p):
                    q = Q[j, k]
                    a0 += abs(R[i, k] - q)
                    a1 += abs(R[i + 1, k] - q)
                    a2 += abs(R[i + 2, k] - q)
                    a3 += abs(R[i + 3, k] - q)
                out[i, j] = a0 * scale
                out[i + 1, j] = a1 * scale
                out[i + 2, j] = a2 * scale
                out[i + 3, j] = a3 * scale
        for i in range(top, n_r):
            for j in range(j0, j1):
                acc = np.float32(0.0)
                for k in range(p):
                    acc += abs(R[i, k] - Q[j, k])
                out[i, j] = acc * scale


@njit(cache=True, nogil=True, error_model="numpy")
def _enhance_kernel(D, half, out):
    """(D[i] - mean(window)) / std(window, ddof=1), the window rows max(0, i - half) ..
    min(n - 1, i + half); two-pass mean and deviations, as MATLAB's std; 0 / 0 is NaN."""
    n, m = D.shape
    for i in range(n):
        a, b = max(0, i - half), min(n - 1, i + half)
        count = b - a + 1
        for j in range(m):
            total = 0.0
            for r in range(a, b + 1):
                total += D[r, j]
            mean = total / count
            ss = 0.0
            for r in range(a, b + 1):
                d = D[r, j] - mean
                ss += d * d
            out[i, j] = (D[i, j] - mean) / np.sqrt(ss / (count - 1))


@njit(cache=True, nogil=True)
def _trajectories(DDp, offs, col0, best):
    """best[s, c] = min over velocities k of sum_t DDp[s + offs[k, t], col0 + c + t]
    (DDp holds +inf rows past the database, so trajectories running off the end are inf)."""
    n_ref, n_c = best.shape
    n_v, n_t = offs.shape
    acc = np.empty(n_c)
    for s in range(n_ref):
        for c in range(n_c):
            best[s, c] = np.inf
        for k in range(n_v):
            for c in range(n_c):
                acc[c] = 0.0
            for t in range(n_t):
                row = s + offs[k, t]
                for c in range(n_c):
                    acc[c] += DDp[row, col0 + c + t]
            for c in range(n_c):
                if acc[c] < best[s, c]:
                    best[s, c] = acc[c]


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
        Velocity range of the trajectories.
    contrast_window : int, default=10
        Local contrast enhancement window (R; R + 1 rows).
    match_window : int, default=10
        Exclusion window around the best match for the second best (R_window; R + 1 rows).
    chunk_size : int, default=512
        Queries processed at once (bounds the memory of the search).
    n_jobs : int or None
        Threads for the difference matrix (the compiled kernel releases the GIL).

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

    _parameter_constraints = {
        "image_size": [tuple, list],
        "patch_size": [Interval(numbers.Integral, 1, None, closed="left")],
        "ds": [Interval(numbers.Integral, 1, None, closed="left")],
        "vmin": [Interval(numbers.Real, 0, None, closed="neither")],
        "vmax": [Interval(numbers.Real, 0, None, closed="neither")],
        "contrast_window": [Interval(numbers.Integral, 1, None, closed="left")],
        "match_window": [Interval(numbers.Integral, 0, None, closed="left")],
        "chunk_size": [Interval(numbers.Integral, 1, None, closed="left")],
        "n_jobs": [numbers.Integral, None],
    }

    def __init__(self, image_size=(32, 64), patch_size=8, ds=10, vmin=0.8, vmax=1.2,
                 contrast_window=10, match_window=10, chunk_size=512, n_jobs=None):
        self.image_size = image_size
        self.patch_size = patch_size
        self.ds = ds
        self.vmin = vmin
        self.vmax = vmax
        self.contrast_window = contrast_window
        self.match_window = match_window
        self.chunk_size = chunk_size
        self.n_jobs = n_jobs

    def _features(self, images):
        if self.vmax < self.vmin:
            raise ValueError(f"vmax={self.vmax} is below vmin={self.vmin}")
        size = tuple(int(s) for s in self.image_size)
        if all(im.shape[:2] == size for im in images) and len({im.shape for im in images}) == 1:
            stack = np.stack([_uint8(im) for im in images])  # no resizing: one vectorised pass
            if stack.ndim == 4 and stack.shape[-1] == 1:
                stack = stack[..., 0]
            thumbs = stack if stack.ndim == 3 else to_grey_uint8(stack)
        else:
            thumbs = np.stack([thumbnail(_uint8(im), size) for im in images])
        return patch_normalise(thumbs, self.patch_size).reshape(len(images), -1)

    # ------------------------------------------------------------------ the matrices
    def _difference(self, queries, scale=None, dtype=np.float64):
        R = self.database_features_.astype(np.float32)
        Q = np.asarray(queries).astype(np.float32)
        scale = 1.0 / len(R) if scale is None else scale
        D = np.empty((len(R), len(Q)), dtype)
        step = max(32, -(-len(Q) // max(1, effective_n_jobs(self.n_jobs))))
        blocks = [slice(s, s + step) for s in range(0, len(Q), step)]
        if len(blocks) == 1:
            _sad(R, Q, D, scale)
        else:  # the kernel releases the GIL: threads share the matrices
            Parallel(n_jobs=self.n_jobs, prefer="threads")(
                delayed(_sad)(R, Q[b], D[:, b], scale) for b in blocks)
        return D

    def _enhance(self, D):
        """Local contrast enhancement along the database axis (before the global shift)."""
        out = np.empty_like(D)
        _enhance_kernel(np.ascontiguousarray(D), self.contrast_window // 2, out)
        return out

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
        return self._difference(self.transform(X))

    def enhanced_matrix(self, X):
        """The contrast-enhanced matrix DD (global minimum subtracted; NaN kept).

        Parameters
        ----------
        X : list of images

        Returns
        -------
        ndarray of float64, shape (n_database, n_query)
        """
        DD = self._enhance(self.difference_matrix(X))
        return DD - np.nanmin(DD)

    # --------------------------------------------------------------------- matching
    def _search(self, query_features):
        """Yield (first query, start scores of a chunk of queries (n_ref, chunk)), and ds.

        Memory: the SAD matrix as float32 (exact integers) until the float64 enhanced matrix
        (with the +inf rows past the end) replaces it; scores only per chunk of queries.
        """
        ds, _, offs = velocity_offsets(self.ds, self.vmin, self.vmax)
        h = ds // 2
        sad = self._difference(query_features, scale=1.0, dtype=np.float32)
        n_ref, n_q = sad.shape
        pad = int(offs.max()) + 1
        DDp = np.empty((n_ref + pad, n_q))
        # the enhancement is invariant to D's scale: D = SAD / n_ref gives the same DD
        _enhance_kernel(sad, self.contrast_window // 2, DDp[:n_ref])
        del sad
        DD = DDp[:n_ref]
        finite = np.isfinite(DD)
        DD -= DD[finite].min() if finite.any() else 0.0
        DD[np.isnan(DD)] = np.inf
        DDp[n_ref:] = np.inf

        def chunks():
            for c0 in range(h, n_q - h, self.chunk_size):  # queries c0..c1-1, contiguous
                c1 = min(n_q - h, c0 + self.chunk_size)
                best = np.empty((n_ref, c1 - c0))
                _trajectories(DDp, offs, c0 - h, best)
                yield c0, best

        return chunks(), ds, n_ref, n_q

    def match(self, query_features):
        """Matches from precomputed query features (see :meth:`predict`)."""
        chunks, ds, n_ref, n_q = self._search(query_features)
        h, half = ds // 2, self.match_window // 2
        index = np.full(n_q, -1, dtype=np.int64)
        score = np.full(n_q, np.nan)
        rows = np.arange(n_ref)[:, None]
        for c0, S in chunks:
            cols = np.arange(S.shape[1])
            best = np.argmin(S, axis=0)  # the first minimum, as MATLAB's min
            best_val = S[best, cols]
            outside = (rows < best[None, :] - half) | (rows > best[None, :] + half)
            second = np.where(outside, S, np.inf).min(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(np.isinf(second), 0.0, best_val / second)
            ok = np.isfinite(best_val) & ~np.isnan(ratio)
            index[c0 + cols[ok]] = best[ok] + h
            score[c0 + cols[ok]] = -ratio[ok]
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


def _uint8(image):
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    return np.clip(np.floor(image * 255.0 + 0.5), 0, 255).astype(np.uint8)
