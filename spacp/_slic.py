"""SLIC superpixels (Achanta et al., TPAMI 2012), compiled with numba.

The same algorithm and distance as scikit-image's and OpenCV's SLIC: seeds on a regular
grid, moved to the lowest gradient of their 3x3 neighbourhood; every centre claims the
pixels of its 2S x 2S window by ``D = d_lab**2 + (d_xy / S)**2 * m**2``; centres move to the
mean of their pixels; ``max_iter`` iterations (5 by default in the segmenter); then
connectivity is enforced as in Achanta's code
(every 4-connected component becomes a segment, and one smaller than a quarter of the mean
size joins the segment met before it in raster order). A benchmark
(``benchmarks/bench_superpixels.py``) shows why it exists: at 2,500 segments on an 854x480
frame the OpenCV and scikit-image implementations alone take longer than the whole budget
for segmentation and description.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def _perturb_seeds(lab, cy, cx):
    h, w = lab.shape[0], lab.shape[1]
    for k in range(cy.shape[0]):
        y0, x0 = int(cy[k]), int(cx[k])
        best = np.inf
        by, bx = y0, x0
        for y in range(max(1, y0 - 1), min(h - 1, y0 + 2)):
            for x in range(max(1, x0 - 1), min(w - 1, x0 + 2)):
                g = 0.0
                for c in range(3):
                    dx = lab[y, x + 1, c] - lab[y, x - 1, c]
                    dy = lab[y + 1, x, c] - lab[y - 1, x, c]
                    g += dx * dx + dy * dy
                if g < best:
                    best = g
                    by, bx = y, x
        cy[k], cx[k] = by, bx


# No fastmath in the two kernels below: with it, the labels of a frame depended on how numba
# built the kernel, not only on the frame (a kernel compiled in the process and the same
# kernel loaded from numba's cache labelled 733 of the 3,566 shared Nordland 64x32 frames
# differently), and so did every result downstream of them under one random_state. Their
# arithmetic is element-wise, so IEEE order costs them nothing measurable
# (docs/superpixels.md, "One build, one result"); tests/test_compiled_kernels.py compares
# the two builds.
@njit(cache=True)
def _assign(L, A, B, cy, cx, cl, ratio, radius, labels, dist):
    """Every centre claims the pixels of its window that it is closer to than any centre
    before it. Row slices of the planes, so that the loop over a window row vectorises
    (2.2x faster than indexing the 2-D planes, the same distances and labels)."""
    h, w = L.shape
    dist[:] = np.inf
    for k in range(cy.shape[0]):
        yk, xk = np.float32(cy[k]), np.float32(cx[k])
        l0, a0, b0 = cl[k, 0], cl[k, 1], cl[k, 2]
        y_lo, y_hi = max(0, int(yk) - radius), min(h, int(yk) + radius + 1)
        x_lo, x_hi = max(0, int(xk) - radius), min(w, int(xk) + radius + 1)
        for y in range(y_lo, y_hi):
            fy = np.float32(y) - yk
            dy2 = fy * fy * ratio
            Lr, Ar, Br = L[y, x_lo:x_hi], A[y, x_lo:x_hi], B[y, x_lo:x_hi]
            dr, lr = dist[y, x_lo:x_hi], labels[y, x_lo:x_hi]
            for t in range(x_hi - x_lo):
                dl = Lr[t] - l0
                da = Ar[t] - a0
                db = Br[t] - b0
                fx = np.float32(x_lo + t) - xk
                d = dl * dl + da * da + db * db + dy2 + fx * fx * ratio
                if d < dr[t]:
                    dr[t] = d
                    lr[t] = k


@njit(cache=True)
def _iterate(lab, cy, cx, step, compactness, n_iter):
    h, w = lab.shape[0], lab.shape[1]
    k_n = cy.shape[0]
    L = np.ascontiguousarray(lab[:, :, 0])
    A = np.ascontiguousarray(lab[:, :, 1])
    B = np.ascontiguousarray(lab[:, :, 2])
    cl = np.empty((k_n, 3), np.float32)
    for k in range(k_n):
        cl[k, 0] = L[int(cy[k]), int(cx[k])]
        cl[k, 1] = A[int(cy[k]), int(cx[k])]
        cl[k, 2] = B[int(cy[k]), int(cx[k])]
    labels = np.full((h, w), -1, np.int32)
    dist = np.empty((h, w), np.float32)
    ratio = np.float32((compactness / step) ** 2)
    radius = int(np.ceil(step))
    sums = np.zeros((k_n, 5))
    counts = np.zeros(k_n, np.int64)
    for it in range(n_iter):
        _assign(L, A, B, cy, cx, cl, ratio, radius, labels, dist)
        if it == n_iter - 1:
            break  # the centres of the last assignment are not needed: only its labels
        sums[:] = 0.0
        counts[:] = 0
        for y in range(h):
            for x in range(w):
                k = labels[y, x]
                if k >= 0:
                    sums[k, 0] += L[y, x]
                    sums[k, 1] += A[y, x]
                    sums[k, 2] += B[y, x]
                    sums[k, 3] += y
                    sums[k, 4] += x
                    counts[k] += 1
        for k in range(k_n):
            if counts[k] > 0:
                n = counts[k]
                cl[k, 0] = sums[k, 0] / n
                cl[k, 1] = sums[k, 1] / n
                cl[k, 2] = sums[k, 2] / n
                cy[k] = sums[k, 3] / n
                cx[k] = sums[k, 4] / n
    return labels


@njit(cache=True)
def enforce_connectivity(labels, min_size):
    """Relabel so that every segment is 4-connected; merge components below ``min_size``.

    Returns the new labels (0..n-1, in raster order of first appearance) and n.
    """
    h, w = labels.shape
    out = np.full((h, w), -1, np.int32)
    qy = np.empty(h * w, np.int32)
    qx = np.empty(h * w, np.int32)
    dy4 = (0, -1, 0, 1)
    dx4 = (-1, 0, 1, 0)
    new = 0
    for y0 in range(h):
        for x0 in range(w):
            if out[y0, x0] >= 0:
                continue
            adjacent = -1
            for n in range(4):
                y, x = y0 + dy4[n], x0 + dx4[n]
                if 0 <= y < h and 0 <= x < w and out[y, x] >= 0:
                    adjacent = out[y, x]
            old = labels[y0, x0]
            out[y0, x0] = new
            qy[0], qx[0] = y0, x0
            count = 1
            i = 0
            while i < count:
                for n in range(4):
                    y, x = qy[i] + dy4[n], qx[i] + dx4[n]
                    if 0 <= y < h and 0 <= x < w and out[y, x] < 0 and labels[y, x] == old:
                        out[y, x] = new
                        qy[count], qx[count] = y, x
                        count += 1
                i += 1
            if count < min_size and adjacent >= 0:
                for j in range(count):
                    out[qy[j], qx[j]] = adjacent
            else:
                new += 1
    return out, new


@njit(cache=True, nogil=True)
def run_end(row, x0):
    """The end (exclusive) of the run of equal labels that starts at ``row[x0]``."""
    x1 = x0 + 1
    while x1 < row.shape[0] and row[x1] == row[x0]:
        x1 += 1
    return x1


@njit(cache=True, nogil=True)
def label_geometry(labels, area, sums, bbox):
    """Area, coordinate sums and bounding box (end exclusive) of every label, a run of
    equal labels along a row at a time (integer sums: exact in any grouping)."""
    h, w = labels.shape
    for k in range(bbox.shape[0]):
        bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3] = h, w, -1, -1
    for y in range(h):
        row = labels[y]
        x0 = 0
        while x0 < w:
            k, x1 = row[x0], run_end(row, x0)
            n = x1 - x0
            area[k] += n
            sums[k, 0] += y * n
            sums[k, 1] += (x0 + x1 - 1) * n // 2
            bbox[k, 0] = min(bbox[k, 0], y)
            bbox[k, 1] = min(bbox[k, 1], x0)
            bbox[k, 2] = max(bbox[k, 2], y + 1)
            bbox[k, 3] = max(bbox[k, 3], x1)
            x0 = x1


def grid_shape(height, width, n_segments):
    """Rows and columns of the seed grid whose product is closest to ``n_segments``."""
    step = np.sqrt(height * width / n_segments)
    best = None
    for ny in {max(1, int(np.floor(height / step))), max(1, int(np.ceil(height / step)))}:
        nx = max(1, int(round(n_segments / ny)))
        nx = min(nx, width)
        score = abs(ny * nx - n_segments)
        if best is None or score < best[0]:
            best = (score, min(ny, height), nx)
    # the columns' way round, where the rows' way is capped at the width (a tall strip):
    # taken only where it comes strictly closer, which no image at least as wide as it is
    # tall meets (their grids stay as they were)
    for nx in sorted({max(1, int(np.floor(width / step))), max(1, int(np.ceil(width / step)))}):
        nx = min(nx, width)
        ny = min(max(1, int(round(n_segments / nx))), height)
        if abs(ny * nx - n_segments) < best[0]:
            best = (abs(ny * nx - n_segments), ny, nx)
    return best[1], best[2]


def slic(lab, n_segments, compactness=10.0, max_iter=10, min_size_factor=0.25):
    """SLIC labels of a Lab image (float32, L in [0, 100]); not yet connected or renumbered.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp._slic import slic
    >>> lab = np.zeros((20, 30, 3), np.float32)
    >>> lab[:, 15:, 0] = 80
    >>> labels = slic(lab, n_segments=6)
    >>> labels.shape, int(labels.max()) + 1
    ((20, 30), 6)
    """
    h, w = lab.shape[:2]
    ny, nx = grid_shape(h, w, n_segments)
    cy = np.repeat((np.arange(ny) + 0.5) * (h / ny), nx)
    cx = np.tile((np.arange(nx) + 0.5) * (w / nx), ny)
    lab = np.ascontiguousarray(lab, dtype=np.float32)
    _perturb_seeds(lab, cy, cx)
    step = np.sqrt(h * w / (ny * nx))
    labels = _iterate(lab, cy, cx, float(step), float(compactness), int(max_iter))
    min_size = max(1, int(min_size_factor * h * w / (ny * nx)))
    out, _ = enforce_connectivity(labels, min_size)
    return out
