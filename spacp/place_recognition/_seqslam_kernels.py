"""SeqSLAM's compiled kernels (orchestrated by :mod:`spacp.place_recognition.seqslam`): the
sums of absolute differences, the contrast enhancement and the trajectory search, each over
a range of columns so that threads can share the work."""

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, fastmath=True)
def sad(R, Q, sr, sq, out, scale, q0, q1):
    """out[i, j] = sum_k |R[i, k] - Q[j, k]| * scale for the queries q0 <= j < q1, from
    float32 copies of uint8 images and their row sums sr, sq.

    |a - b| = a + b - 2 min(a, b): one min and one add per element instead of a
    subtraction, an absolute value and an add. Every partial sum is an integer below 2**24,
    exact in float32 in any order, for images of at most 32,896 pixels (510 a pixel: the
    callers pass longer ones in runs of that many, ``seqslam._EXACT_PIXELS``). Blocks of 4
    database rows x 4 queries keep 16 sums in registers, so that each value loaded is used
    four times; queries in runs of 128 (1 MB) stay in cache while the database streams past
    (runs of 32: 15% slower at 35,768 rows).
    """
    n_r, p = R.shape[0], R.shape[1]
    top = n_r - n_r % 4
    for j0 in range(q0, q1, 128):
        j1 = min(q1, j0 + 128)
        jt = j1 - (j1 - j0) % 4
        for i in range(0, top, 4):
            for j in range(j0, jt, 4):
                a00 = np.float32(0.0)
                a01 = np.float32(0.0)
                a02 = np.float32(0.0)
                a03 = np.float32(0.0)
                a10 = np.float32(0.0)
                a11 = np.float32(0.0)
                a12 = np.float32(0.0)
                a13 = np.float32(0.0)
                a20 = np.float32(0.0)
                a21 = np.float32(0.0)
                a22 = np.float32(0.0)
                a23 = np.float32(0.0)
                a30 = np.float32(0.0)
                a31 = np.float32(0.0)
                a32 = np.float32(0.0)
                a33 = np.float32(0.0)
                for k in range(p):
                    q0_, q1_, q2_, q3_ = Q[j, k], Q[j + 1, k], Q[j + 2, k], Q[j + 3, k]
                    r0, r1, r2, r3 = R[i, k], R[i + 1, k], R[i + 2, k], R[i + 3, k]
                    a00 += min(r0, q0_)
                    a01 += min(r0, q1_)
                    a02 += min(r0, q2_)
                    a03 += min(r0, q3_)
                    a10 += min(r1, q0_)
                    a11 += min(r1, q1_)
                    a12 += min(r1, q2_)
                    a13 += min(r1, q3_)
                    a20 += min(r2, q0_)
                    a21 += min(r2, q1_)
                    a22 += min(r2, q2_)
                    a23 += min(r2, q3_)
                    a30 += min(r3, q0_)
                    a31 += min(r3, q1_)
                    a32 += min(r3, q2_)
                    a33 += min(r3, q3_)
                out[i + 0, j + 0] = (sr[i + 0] + sq[j + 0] - 2 * a00) * scale
                out[i + 0, j + 1] = (sr[i + 0] + sq[j + 1] - 2 * a01) * scale
                out[i + 0, j + 2] = (sr[i + 0] + sq[j + 2] - 2 * a02) * scale
                out[i + 0, j + 3] = (sr[i + 0] + sq[j + 3] - 2 * a03) * scale
                out[i + 1, j + 0] = (sr[i + 1] + sq[j + 0] - 2 * a10) * scale
                out[i + 1, j + 1] = (sr[i + 1] + sq[j + 1] - 2 * a11) * scale
                out[i + 1, j + 2] = (sr[i + 1] + sq[j + 2] - 2 * a12) * scale
                out[i + 1, j + 3] = (sr[i + 1] + sq[j + 3] - 2 * a13) * scale
                out[i + 2, j + 0] = (sr[i + 2] + sq[j + 0] - 2 * a20) * scale
                out[i + 2, j + 1] = (sr[i + 2] + sq[j + 1] - 2 * a21) * scale
                out[i + 2, j + 2] = (sr[i + 2] + sq[j + 2] - 2 * a22) * scale
                out[i + 2, j + 3] = (sr[i + 2] + sq[j + 3] - 2 * a23) * scale
                out[i + 3, j + 0] = (sr[i + 3] + sq[j + 0] - 2 * a30) * scale
                out[i + 3, j + 1] = (sr[i + 3] + sq[j + 1] - 2 * a31) * scale
                out[i + 3, j + 2] = (sr[i + 3] + sq[j + 2] - 2 * a32) * scale
                out[i + 3, j + 3] = (sr[i + 3] + sq[j + 3] - 2 * a33) * scale
        # what the 4 x 4 blocks left: the last queries of the run for every row, and the
        # last rows for the other queries
        for i in range(n_r):
            for j in range(jt if i < top else j0, j1):
                acc = np.float32(0.0)
                for k in range(p):
                    acc += min(R[i, k], Q[j, k])
                out[i, j] = (sr[i] + sq[j] - 2 * acc) * scale


@njit(cache=True, nogil=True, error_model="numpy")
def enhance(D, half, out, j0, j1):
    """(D[i] - mean(window)) / std(window, ddof=1) for the columns j0 <= j < j1, the window
    rows max(0, i - half) .. min(n - 1, i + half); 0 / 0 is NaN.

    D holds integers (sums of absolute differences), so the window sums kept running from
    row to row are exact: the mean equals MATLAB's. The deviations are then summed in a
    second pass, as MATLAB's std does.
    """
    n = D.shape[0]
    m = j1 - j0
    total = np.zeros(m)
    mean = np.empty(m)
    ss = np.empty(m)
    lo, hi = 0, -1  # the rows lo..hi are in total
    for i in range(n):
        a, b = max(0, i - half), min(n - 1, i + half)
        while hi < b:
            hi += 1
            row = D[hi, j0:j1]
            for j in range(m):
                total[j] += row[j]
        while lo < a:
            row = D[lo, j0:j1]
            for j in range(m):
                total[j] -= row[j]
            lo += 1
        count = b - a + 1
        for j in range(m):
            mean[j] = total[j] / count
            ss[j] = 0.0
        for r in range(a, b + 1):
            row = D[r, j0:j1]
            for j in range(m):
                d = row[j] - mean[j]
                ss[j] += d * d
        o = out[i, j0:j1]
        row = D[i, j0:j1]
        for j in range(m):
            o[j] = (row[j] - mean[j]) / np.sqrt(ss[j] / (count - 1))


@njit(cache=True, nogil=True)
def trajectories(DDp, offs, col0, best, c0, c1):
    """best[s, c] = min over velocities k of sum_t DDp[s + offs[k, t], col0 + c + t] for
    the columns c0 <= c < c1 of best (DDp holds +inf rows past the database, so trajectories
    running off the end are inf). Sums run over t in order, a run of columns at a time
    (row slices, so that the loops over columns vectorise)."""
    n_ref = best.shape[0]
    n_v, n_t = offs.shape
    m = c1 - c0
    acc = np.empty(m)
    for s in range(n_ref):
        b = best[s, c0:c1]
        b[:] = np.inf
        for k in range(n_v):
            row = DDp[s + offs[k, 0], col0 + c0: col0 + c1]
            for c in range(m):
                acc[c] = row[c]
            for t in range(1, n_t):
                row = DDp[s + offs[k, t], col0 + c0 + t: col0 + c1 + t]
                for c in range(m):
                    acc[c] += row[c]
            for c in range(m):
                b[c] = min(b[c], acc[c])


@njit(cache=True, nogil=True)
def best_two(S, half, best, best_val, second, j0, j1):
    """For the columns j0 <= j < j1 of S: the first row of the minimum (``np.argmin``), its
    value, and the minimum over the rows outside ``best +- half``; row by row, so that
    the loops over the columns of a row vectorise (S holds no NaN)."""
    n = S.shape[0]
    for j in range(j0, j1):
        best[j] = 0
        best_val[j] = S[0, j]
        second[j] = np.inf
    for i in range(1, n):
        row = S[i]
        for j in range(j0, j1):
            if row[j] < best_val[j]:
                best_val[j] = row[j]
                best[j] = i
    for i in range(n):
        row = S[i]
        for j in range(j0, j1):
            if (i < best[j] - half or i > best[j] + half) and row[j] < second[j]:
                second[j] = row[j]
