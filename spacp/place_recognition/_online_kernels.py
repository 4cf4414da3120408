"""OnlineSeqSLAM's compiled kernels: one query column at a time, over a range of database
rows (so that threads can share a frame's work). Each mirrors the arithmetic of the batch
kernel it stands for (:mod:`spacp.place_recognition._seqslam_kernels`) operation for
operation, so that a column comes out bit for bit as the batch's."""

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def sad_column(R, q, out, r0, r1):
    """out[i] = sum_k |R[i, k] - q[k]| for the database rows r0 <= i < r1, from the uint8
    features themselves (1 byte an entry read, not the batch's 4): integers, equal to the
    batch's exact sums of absolute differences (``out`` float32, or float64 for the
    thumbnails whose sums float32 cannot hold: the batch's dtype)."""
    p = R.shape[1]
    for i in range(r0, r1):
        row = R[i]
        acc = 0
        for k in range(p):  # vectorised: reading the row is the cost (memory bound)
            acc += abs(np.int16(row[k]) - np.int16(q[k]))
        out[i] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def enhance_column(d, half, out, r0, r1):
    """out[i] = (d[i] - mean) / std(ddof=1) over the rows max(0, i - half) ..
    min(n - 1, i + half) of one column d of sums of absolute differences, for r0 <= i < r1:
    the batch's ``enhance`` on one column (exact window sums, then the squared deviations
    summed in row order)."""
    n = d.shape[0]
    for i in range(r0, r1):
        a, b = max(0, i - half), min(n - 1, i + half)
        total = 0.0
        for r in range(a, b + 1):
            total += d[r]
        count = b - a + 1
        mean = total / count
        ss = 0.0
        for r in range(a, b + 1):
            x = d[r] - mean
            ss += x * x
        out[i] = (d[i] - mean) / np.sqrt(ss / (count - 1))


@njit(cache=True, nogil=True, error_model="numpy")
def enhance_across(ring, slots, i_local, out, r0, r1):
    """The enhancement along the queries of one query column: for every database row
    r0 <= i < r1, (ring[slots[i_local], i] - mean) / std(ddof=1) over the columns
    ring[slots[0]], ..., ring[slots[-1]] (the query's window, in query order): the batch's
    ``enhance`` on the transposed matrix, one output row of it."""
    count = slots.shape[0]
    for i in range(r0, r1):
        total = 0.0
        for t in range(count):
            total += ring[slots[t], i]
        mean = total / count
        ss = 0.0
        for t in range(count):
            x = ring[slots[t], i] - mean
            ss += x * x
        out[i] = (ring[slots[i_local], i] - mean) / np.sqrt(ss / (count - 1))


@njit(cache=True, nogil=True)
def ready_column(col, offset, n_ref):
    """In place: ``offset`` subtracted, NaN as +inf (decision 9), the rows past the
    database (the padding) +inf, as the batch's ``_ready``."""
    for i in range(n_ref):
        v = col[i] - offset
        col[i] = np.inf if np.isnan(v) else v
    for i in range(n_ref, col.shape[0]):
        col[i] = np.inf


@njit(cache=True, nogil=True)
def trajectories_column(ring, slots, offs, best, s0, s1):
    """best[s] = min over velocities k of sum_t ring[slots[t], s + offs[k, t]] for the
    starts s0 <= s < s1: the batch's ``trajectories`` for one query, the sums run over t in
    the same order. Starts in blocks of 1,024, so that the ds + 1 columns' rows a block
    reads stay in cache over the velocities."""
    n_v, n_t = offs.shape
    acc = np.empty(min(1024, max(0, s1 - s0)))
    for b0 in range(s0, s1, 1024):
        m = min(1024, s1 - b0)
        b = best[b0:b0 + m]
        b[:] = np.inf
        for k in range(n_v):
            col = ring[slots[0]]
            o = b0 + offs[k, 0]
            for c in range(m):
                acc[c] = col[c + o]
            for t in range(1, n_t):
                col = ring[slots[t]]
                o = b0 + offs[k, t]
                for c in range(m):
                    acc[c] += col[c + o]
            for c in range(m):
                b[c] = min(b[c], acc[c])
