"""The compiled kernels of the vocabulary tree: k-means of a node, and greedy descent.

Orchestrated by :mod:`spacp.vocabulary`, which builds the tree level by level and reads as
the algorithm's steps; this module is the arithmetic.

Compiled with numba (benchmarks/bench_vocabulary.py): per-node Lloyd iterations in numpy
spent most of their time in per-call overhead at the deep levels, and the descent must
reach 1e6 descriptors/s. One distance function serves k-means and descent alike, so that
greedy descent reproduces the training partition exactly.
"""

import numba
import numpy as np
from numba import njit, prange

_SAMPLE = 20000  # Lloyd iterations of a node run on at most this many of its points


@njit(cache=True, nogil=True, fastmath=True)
def _sqdist(X, i, C, c):
    d = np.float32(0.0)
    for j in range(X.shape[1]):
        t = X[i, j] - C[c, j]
        d += t * t
    return d


@njit(cache=True, nogil=True)
def _nearest(X, i, C, first, count):
    best = np.inf
    best_c = first
    for c in range(first, first + count):
        d = _sqdist(X, i, C, c)
        if d < best:
            best = d
            best_c = c
    return best_c, best


@njit(cache=True, nogil=True)
def _pick(d2, target):
    """The first point whose running sum of ``d2`` exceeds ``target`` (the last if none):
    k-means++'s draw of a point with probability proportional to ``d2``."""
    acc = 0.0
    for i in range(d2.shape[0]):
        acc += d2[i]
        if acc > target:
            return i
    return d2.shape[0] - 1


@njit(cache=True, nogil=True)
def _kmeanspp(X, k, uniforms, C):
    """k-means++ seeding of C (k, d) from X; uniforms: k random numbers in [0, 1)."""
    n = X.shape[0]
    C[0] = X[min(int(uniforms[0] * n), n - 1)]
    d2 = np.empty(n)
    for i in range(n):
        d2[i] = _sqdist(X, i, C, 0)
    for c in range(1, k):
        total = d2.sum()
        if total <= 0.0:
            pick = min(int(uniforms[c] * n), n - 1)
        else:
            pick = _pick(d2, uniforms[c] * total)
        C[c] = X[pick]
        for i in range(n):
            d = _sqdist(X, i, C, c)
            if d < d2[i]:
                d2[i] = d


@njit(cache=True, nogil=True)
def _lloyd(X, C, max_iter, tol):
    n, dim = X.shape
    k = C.shape[0]
    labels = np.zeros(n, np.int64)
    dist = np.empty(n, np.float32)
    sums = np.zeros((k, dim))
    counts = np.zeros(k, np.int64)
    done = 0
    for _ in range(max_iter):
        done += 1
        sums[:] = 0.0
        counts[:] = 0
        for i in range(n):
            c, d = _nearest(X, i, C, 0, k)
            labels[i] = c
            dist[i] = d
            counts[c] += 1
            for j in range(dim):
                sums[c, j] += X[i, j]
        shift = 0.0
        for c in range(k):
            if counts[c] == 0:  # refill an empty cluster with the farthest point
                far = np.argmax(dist)
                dist[far] = 0.0
                for j in range(dim):
                    sums[c, j] = X[far, j]
                counts[c] = 1
            for j in range(dim):
                v = np.float32(sums[c, j] / counts[c])
                shift = max(shift, abs(v - C[c, j]))
                C[c, j] = v
        if shift <= tol:
            break
    return done


@njit(cache=True, nogil=True)
def _assign(X, C, labels):
    for i in range(X.shape[0]):
        labels[i], _ = _nearest(X, i, C, 0, C.shape[0])


def kmeans(X, k, rng, max_iter, tol=1e-4):
    """k-means of X into at most k clusters; returns (centres, labels, iterations), the
    labels being the nearest final centre of every point (empty clusters dropped)."""
    sample = X if len(X) <= _SAMPLE else X[np.sort(rng.choice(len(X), _SAMPLE, replace=False))]
    C = np.empty((k, X.shape[1]), np.float32)
    _kmeanspp(sample, k, rng.random(k), C)
    iterations = _lloyd(sample, C, max_iter, tol)
    labels = np.empty(len(X), np.int64)
    _assign(X, C, labels)
    used = np.unique(labels)
    remap = np.full(k, -1)
    remap[used] = np.arange(len(used))
    return C[used], remap[labels], iterations



@njit(cache=True, nogil=True)
def _leaf(X, i, centres, first_child, n_children, leaf_word):
    """The word of descriptor i by greedy descent, or -1 if a distance is not finite."""
    node = 0
    while n_children[node] > 0:
        node, d = _nearest(X, i, centres, first_child[node], n_children[node])
        if not np.isfinite(d):
            return -1
    return leaf_word[node]


@njit(cache=True, nogil=True)
def _descend(X, centres, first_child, n_children, leaf_word, out):
    bad = 0
    for i in range(X.shape[0]):
        out[i] = _leaf(X, i, centres, first_child, n_children, leaf_word)
        if out[i] < 0:
            bad += 1
    return bad


@njit(cache=True, nogil=True, parallel=True)
def _descend_threads(X, centres, first_child, n_children, leaf_word, out):
    # numba's threads scale better than joblib threads over chunks (1.11 M against 0.87 M
    # descriptors/s on 2 cores)
    bad = 0
    for i in prange(X.shape[0]):
        out[i] = _leaf(X, i, centres, first_child, n_children, leaf_word)
        if out[i] < 0:
            bad += 1
    return bad


def descend(X, centres, first_child, n_children, leaf_word, threads=1):
    """The word of every row of X (float32, C-contiguous) by greedy descent through the tree
    (``n_children[node] == 0`` at a leaf, whose word is ``leaf_word[node]``), on
    ``threads`` of numba's threads; returns (words as int32, -1 where a distance was not
    finite, and how many such rows), so that validating the input costs no extra pass."""
    out = np.empty(len(X), np.int32)
    args = (centres, first_child, n_children, leaf_word, out)
    threads = min(threads, numba.config.NUMBA_NUM_THREADS)
    if threads <= 1 or len(X) < 10000:
        return out, int(_descend(X, *args))
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        return out, int(_descend_threads(X, *args))
    finally:
        numba.set_num_threads(previous)


@njit(cache=True, nogil=True)
def permute_rows(D, order):
    """``D[:] = D[order]`` in place for a permutation ``order``, cycle by cycle with one row
    of scratch (a vocabulary's training sample is put in input order without a copy)."""
    n = D.shape[0]
    done = np.zeros(n, np.bool_)
    scratch = np.empty(D.shape[1], D.dtype)
    for start in range(n):
        if done[start]:
            continue
        scratch[:] = D[start]
        i = start
        while True:
            done[i] = True
            j = order[i]
            if j == start:
                D[i] = scratch
                break
            D[i] = D[j]
            i = j
