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
from numba import njit, prange
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted

from .._validation import check_images
from ._preprocess import patch_normalise, thumbnail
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


@njit(cache=True, nogil=True, parallel=False)
def _sad(R, Q, out, scale):
    for j in range(Q.shape[0]):
        for i in range(R.shape[0]):
            acc = 0
            for k in range(R.shape[1]):
                acc += abs(np.int32(R[i, k]) - np.int32(Q[j, k]))
            out[i, j] = acc * scale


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
    }

    def __init__(self, image_size=(32, 64), patch_size=8, ds=10, vmin=0.8, vmax=1.2,
                 contrast_window=10, match_window=10, chunk_size=512):
        self.image_size = image_size
        self.patch_size = patch_size
        self.ds = ds
        self.vmin = vmin
        self.vmax = vmax
        self.contrast_window = contrast_window
        self.match_window = match_window
        self.chunk_size = chunk_size

    def _features(self, images):
        if self.vmax < self.vmin:
            raise ValueError(f"vmax={self.vmax} is below vmin={self.vmin}")
        size = tuple(int(s) for s in self.image_size)
        thumbs = np.stack([thumbnail(_uint8(im), size) for im in images])
        return patch_normalise(thumbs, self.patch_size).reshape(len(images), -1)

    # ------------------------------------------------------------------ the matrices
    def _difference(self, queries):
        R = np.ascontiguousarray(self.database_features_)
        Q = np.ascontiguousarray(queries)
        D = np.empty((len(R), len(Q)))
        _sad(R, Q, D, 1.0 / len(R))
        return D

    def _enhance(self, D):
        """Local contrast enhancement along the database axis (before the global shift):
        sliding windows for the interior rows, the clipped windows of the ends one by one."""
        n = len(D)
        half = self.contrast_window // 2
        out = np.empty_like(D)
        with np.errstate(invalid="ignore", divide="ignore"):
            edge = [i for i in range(n) if i < half or i > n - 1 - half]
            for i in edge:
                window = D[max(0, i - half):min(n - 1, i + half) + 1]
                out[i] = (D[i] - window.mean(axis=0)) / window.std(axis=0, ddof=1)
            if n > 2 * half:
                for c in range(0, D.shape[1], self.chunk_size):
                    block = D[:, c:c + self.chunk_size]
                    win = np.lib.stride_tricks.sliding_window_view(block, 2 * half + 1, axis=0)
                    mid = block[half:n - half]
                    out[half:n - half, c:c + self.chunk_size] = (
                        (mid - win.mean(axis=-1)) / win.std(axis=-1, ddof=1))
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
        """(start scores (n_ref, n_q) with NaN outside the valid queries, ds)."""
        ds, _, offs = velocity_offsets(self.ds, self.vmin, self.vmax)
        h = ds // 2
        DD = self._enhance(self._difference(query_features))
        DD -= np.nanmin(DD) if np.isfinite(DD).any() else 0.0
        DD[np.isnan(DD)] = np.inf
        n_ref, n_q = DD.shape
        pad = int(offs.max()) + 1
        DDp = np.vstack([DD, np.full((pad, n_q), np.inf)])
        scores = np.full((n_ref, n_q), np.nan)
        valid = np.arange(h, n_q - h)
        for start in range(0, len(valid), self.chunk_size):
            cols = valid[start:start + self.chunk_size]
            best = np.full((n_ref, len(cols)), np.inf)
            for k in range(len(offs)):
                acc = np.zeros((n_ref, len(cols)))
                for t in range(ds + 1):
                    o = offs[k, t]
                    acc += DDp[o:o + n_ref, cols - h + t]
                np.minimum(best, acc, out=best)
            scores[:, cols] = best
        return scores, ds

    def match(self, query_features):
        """Matches from precomputed query features (see :meth:`predict`)."""
        scores, ds = self._search(query_features)
        n_ref, n_q = scores.shape
        h, half = ds // 2, self.match_window // 2
        index = np.full(n_q, -1, dtype=np.int64)
        score = np.full(n_q, np.nan)
        valid = np.flatnonzero(~np.isnan(scores).all(axis=0))
        if valid.size == 0:
            return Matches(index, score)
        S = scores[:, valid]
        best = np.argmin(S, axis=0)  # the first minimum, as MATLAB's min
        best_val = S[best, np.arange(len(valid))]
        rows = np.arange(n_ref)[:, None]
        outside = (rows < best[None, :] - half) | (rows > best[None, :] + half)
        second = np.where(outside, S, np.inf).min(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(np.isinf(second), 0.0, best_val / second)
        ok = np.isfinite(best_val) & ~np.isnan(ratio)
        index[valid[ok]] = best[ok] + h
        score[valid[ok]] = -ratio[ok]
        return Matches(index, score)

    def similarity(self, query_features):
        """``-score`` of the best trajectory starting at every database frame, placed at its
        centre ``s + ds / 2``: (n_query, n_database), NaN where undefined."""
        scores, ds = self._search(query_features)
        h = ds // 2
        n_ref, n_q = scores.shape
        S = np.full((n_q, n_ref), np.nan)
        S[:, h:] = -scores[: n_ref - h].T
        S[np.isinf(S)] = np.nan
        return S


def _uint8(image):
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    return np.clip(np.floor(image * 255.0 + 0.5), 0, 255).astype(np.uint8)
