"""Upright SURF (U-SURF), 128-dim extended, for many keypoints of one image at once.

Definition (reference section 4, decision 3). A keypoint at the continuous position
``(cy, cx)`` (pixel ``(r, c)`` covers ``[r, r + 1) x [c, c + 1)``) with scale ``s``:

1. The window of side ``21 s`` centred on the keypoint is resampled to a 21x21 patch by area
   averaging: patch pixel ``(i, j)`` is the mean of the (piecewise constant) image over
   ``[cy + (i - 10.5) s, cy + (i - 9.5) s] x [cx + (j - 10.5) s, cx + (j - 9.5) s]``;
   outside the image the border pixels are repeated.
2. Haar responses as 2x2 differences on the 20x20 grid:
   ``dx = P[i, j+1] - P[i, j] + P[i+1, j+1] - P[i+1, j]`` and
   ``dy = P[i+1, j] - P[i, j] + P[i+1, j+1] - P[i, j+1]`` (x to the right, y downwards);
   a response not larger than ``1e-9 * max|P|`` is rounding noise and set to exactly 0.
3. Both weighted by ``g[i] g[j]``, ``g`` the Gaussian of sigma 3.3 samples over 20 samples,
   normalised to sum 1 (OpenCV's ``getGaussianKernel(20, 3.3)``).
4. 4x4 cells of 5x5 samples, row-major; per cell
   ``[sum dx | dy>=0, sum |dx| | dy>=0, sum dx | dy<0, sum |dx| | dy<0,
   sum dy | dx>=0, sum |dy| | dx>=0, sum dy | dx<0, sum |dy| | dx<0]``.
5. The 128 values divided by ``(L2 norm + FLT_EPSILON)``.

Unlike OpenCV's nonfree U-SURF, whose window is read rotated by 90 degrees, the window is
read axis-aligned: ``dx`` is the derivative along the columns.

The kernel is compiled with numba: measured on 854x480 frames at 2,500 superpixels, the best
numpy formulation (separable area resampling as batched matrix products, cell sums as
reshapes) took 94 ms per frame, above the 60 ms budget for all descriptors; the compiled
loop takes a few milliseconds (benchmarks/bench_superpixels.py).
"""

import numpy as np
from numba import njit

PATCH = 21
_FLT_EPSILON = float(np.finfo(np.float32).eps)
_NOISE = 1e-9  # relative to the patch maximum: smaller responses are rounding noise


def gaussian_weights():
    """The 20x20 Gaussian weights (sigma 3.3 samples, each axis normalised to sum 1)."""
    i = np.arange(PATCH - 1, dtype=np.float64)
    g = np.exp(-((i - (PATCH - 2) / 2.0) ** 2) / (2 * 3.3**2))
    g /= g.sum()
    return np.outer(g, g)


_G = gaussian_weights()


@njit(cache=True, nogil=True)
def _weights(lo, s, m, first, weight):
    """Overlap of patch pixel i ([lo + i s, lo + (i+1) s]) with image pixels first[i] + t."""
    for i in range(PATCH):
        a, b = lo + i * s, lo + (i + 1) * s
        first[i] = int(np.floor(a))
        for t in range(m):
            r = first[i] + t
            weight[i, t] = max(0.0, min(b, r + 1.0) - max(a, float(r)))


@njit(cache=True, nogil=True)
def _kernel(image, cy, cx, scale, g, out):
    h, w = image.shape
    n = cy.shape[0]
    p = np.empty((PATCH, PATCH))
    m_max = int(np.ceil(scale.max())) + 2 if n else 2
    wy = np.empty((PATCH, m_max))
    wx = np.empty((PATCH, m_max))
    fy = np.empty(PATCH, np.int64)
    fx = np.empty(PATCH, np.int64)
    cols = np.empty((m_max, PATCH), np.int64)
    wxt = np.empty((m_max, PATCH))
    tmp = np.empty((PATCH * m_max + m_max, PATCH))
    o = np.empty(128)  # the descriptor being summed
    hx = np.empty(PATCH - 1)
    hy = np.empty(PATCH - 1)
    for q in range(n):
        s = scale[q]
        m = int(np.ceil(s)) + 2
        _weights(cy[q] - 10.5 * s, s, m, fy, wy)
        _weights(cx[q] - 10.5 * s, s, m, fx, wx)
        for t in range(m):
            for j in range(PATCH):
                cols[t, j] = min(max(fx[j] + t, 0), w - 1)
                wxt[t, j] = wx[j, t]
        # separable area average: first along the columns for every window row (clamped
        # column indices and weights laid out by tap, so that the loops over the 21 patch
        # columns vectorise; every sum keeps its order, tap by tap) ...
        r0 = fy[0]
        n_rows = fy[PATCH - 1] + m - r0
        for rr in range(n_rows):
            row = image[min(max(r0 + rr, 0), h - 1)]
            tr = tmp[rr]
            for j in range(PATCH):
                tr[j] = 0.0
            for t in range(m):
                ct, wt = cols[t], wxt[t]
                for j in range(PATCH):
                    tr[j] += wt[j] * row[ct[j]]
        # ... then along the rows
        inv = 1.0 / (s * s)
        for i in range(PATCH):
            off = fy[i] - r0
            pr = p[i]
            for j in range(PATCH):
                pr[j] = 0.0
            for t in range(m):
                wt = wy[i, t]
                tt = tmp[off + t]
                for j in range(PATCH):
                    pr[j] += wt * tt[j]
            for j in range(PATCH):
                pr[j] *= inv
        # Haar responses, Gaussian weights, the extended sums per 5x5 cell; responses
        # below the rounding noise of the patch are exactly 0 (so that a flat direction,
        # e.g. rows repeated at the border, does not choose a sign by rounding). A row of
        # responses first (vectorised), then their sums by sign (an index, not a branch)
        tiny = 0.0
        for i in range(PATCH):
            for j in range(PATCH):
                tiny = max(tiny, abs(p[i, j]))
        tiny *= _NOISE
        for k in range(128):
            o[k] = 0.0
        for i in range(PATCH - 1):
            p0, p1, gi = p[i], p[i + 1], g[i]
            for j in range(PATCH - 1):
                dx = p0[j + 1] - p0[j] + p1[j + 1] - p1[j]
                dy = p1[j] - p0[j] + p1[j + 1] - p0[j + 1]
                hx[j] = 0.0 if abs(dx) <= tiny else dx * gi[j]
                hy[j] = 0.0 if abs(dy) <= tiny else dy * gi[j]
            row_base = (i // 5) * 32
            for j in range(PATCH - 1):
                dx, dy = hx[j], hy[j]
                base = row_base + (j // 5) * 8
                sy = 0 if dy >= 0.0 else 2
                sx = 4 if dx >= 0.0 else 6
                o[base + sy] += dx
                o[base + sy + 1] += abs(dx)
                o[base + sx] += dy
                o[base + sx + 1] += abs(dy)
        norm = 0.0
        for k in range(128):
            norm += o[k] * o[k]
        norm = np.sqrt(norm) + _FLT_EPSILON
        for k in range(128):
            out[q, k] = o[k] / norm


def usurf(image, cy, cx, scale):
    """U-SURF-128 descriptors of keypoints on a grey image.

    Parameters
    ----------
    image : ndarray of float, shape (H, W)
        Grey image.
    cy, cx : ndarray of float, shape (n,)
        Keypoint positions in continuous coordinates (pixel centres at ``r + 0.5``).
    scale : ndarray of float, shape (n,)
        SURF scale s of every keypoint (the window is 21 s wide; must be > 0).

    Returns
    -------
    ndarray of float32, shape (n, 128)
        Unit-norm descriptors (all zeros for a flat window).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp._usurf import usurf
    >>> image = np.zeros((40, 40)); image[:, 20:] = 255.0   # a vertical step edge
    >>> d = usurf(image, np.array([20.0]), np.array([20.0]), np.array([1.5]))
    >>> d.shape, round(float(np.linalg.norm(d)), 5)
    ((1, 128), 1.0)
    """
    image = np.ascontiguousarray(image, dtype=np.float64)
    cy, cx, scale = (np.ascontiguousarray(a, dtype=np.float64) for a in (cy, cx, scale))
    if not (len(cy) == len(cx) == len(scale)):
        raise ValueError("cy, cx and scale must have the same length")
    if len(scale) and not (scale > 0).all():
        raise ValueError("every U-SURF scale must be positive")
    out = np.empty((len(cy), 128))
    _kernel(image, cy, cx, scale, _G, out)
    return out.astype(np.float32)
