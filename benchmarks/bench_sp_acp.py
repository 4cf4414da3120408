"""SP-ACP core: vocabulary fit (time, peak memory), quantisation throughput, model size,
and the cost of prediction on top of segmentation and description.

Every fit runs in a fresh child process so that its peak resident memory (ru_maxrss) is its
own. Descriptors are 159-dim float32 drawn around 3,000 random centres (for the scale rows),
or real superpixel descriptors of the shared 854x480 Nordland frames (for the prediction
rows, with --data or $SPACP_DATA).

    python benchmarks/bench_sp_acp.py [--sizes 100000 1000000] [--data DIR]
"""

import argparse
import multiprocessing as mp
import os
import pickle
import resource
import statistics
import time

import numpy as np

_QUANTISE_REPEATS = 5  # passes over the 1 M query descriptors in every process


def _descriptors(n, seed=0, chunk=100_000):
    """n descriptors around 3,000 random centres, generated in chunks (no temporaries of
    the full size, so that the peak memory of a fit is the fit's own)."""
    rng = np.random.default_rng(seed)
    centres = rng.random((3000, 159)).astype(np.float32)
    out = np.empty((n, 159), np.float32)
    for s in range(0, n, chunk):
        m = min(chunk, n - s)
        out[s:s + m] = centres[rng.integers(0, 3000, m)]
        out[s:s + m] += 0.1 * rng.standard_normal((m, 159), dtype=np.float32)
    return out


def numpy_descend(voc, X):
    """Greedy descent in numpy: level by level, descriptors grouped by node (argsort),
    one BLAS product per node with its children's centres."""
    node = np.zeros(len(X), np.int64)
    sq = np.einsum("ij,ij->i", X, X)
    centres = voc.node_centers_
    c_sq = np.einsum("ij,ij->i", centres, centres)
    while True:
        inner = voc.node_n_children_[node] > 0
        if not inner.any():
            break
        idx = np.flatnonzero(inner)
        order = idx[np.argsort(node[idx], kind="stable")]
        groups, starts = np.unique(node[order], return_index=True)
        ends = np.r_[starts[1:], len(order)]
        for g, a, b in zip(groups, starts, ends):
            rows = order[a:b]
            f, k = voc.node_first_child_[g], voc.node_n_children_[g]
            C = centres[f:f + k]
            d = sq[rows, None] - 2 * (X[rows] @ C.T) + c_sq[None, f:f + k]
            node[rows] = f + d.argmin(axis=1)
    return voc.node_word_[node]


def _fit_case(n, queue):
    from spacp import HierarchicalVocabulary

    X = _descriptors(n)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    fit_s = {}
    for jobs in (1, 2):  # the same tree on any number of threads
        t = time.perf_counter()
        voc = HierarchicalVocabulary(n_words=10000, random_state=0, n_jobs=jobs).fit(X)
        fit_s[jobs] = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    Q = _descriptors(1_000_000, seed=1)
    rates = {}
    for jobs in (1, 2):
        voc.set_params(n_jobs=jobs)
        voc.predict(Q[:1000])
        seconds = []
        for _ in range(_QUANTISE_REPEATS):  # the median of a few passes: one is noisy
            t = time.perf_counter()
            voc.predict(Q)
            seconds.append(time.perf_counter() - t)
        rates[jobs] = len(Q) / statistics.median(seconds)
    t = time.perf_counter()
    agree = (numpy_descend(voc, Q[:200_000]) == voc.predict(Q[:200_000])).mean()
    rates["numpy"] = 200_000 / (time.perf_counter() - t)
    rates["agree"] = agree
    queue.put((fit_s, peak / 1024, base / 1024, voc.n_words_, rates))


def _model_size(data):
    """Size of a fitted 10,000-word predictor (both vocabularies with patches)."""
    from spacp import HierarchicalVocabulary, TranslationDictionary

    voc = HierarchicalVocabulary(n_words=10000, random_state=0).fit(_descriptors(200000))
    voc.word_patches_ = np.zeros((voc.n_words_, 16, 16, 3), np.float32)
    rng = np.random.default_rng(0)
    d = TranslationDictionary()
    from scipy import sparse

    nnz = 3_000_000
    d.counts_ = sparse.csr_matrix((rng.integers(1, 100, nnz), (rng.integers(0, 10000, nnz),
                                   rng.integers(0, 10000, nnz))), shape=(10000, 10000))
    return len(pickle.dumps((voc, voc, d), protocol=5)) / 1e6, nnz


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--data", default=os.environ.get("SPACP_DATA"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--fit-repeats", type=int, default=3,
                        help="fresh processes per size (fit and quantisation rows)")
    parser.add_argument("--no-prediction", action="store_true",
                        help="skip the model size and the prediction rows")
    args = parser.parse_args()
    ctx = mp.get_context("spawn")

    print("| descriptors | words | fit s, 1 thread | 2 threads | peak RSS MB (before fit) | "
          "quantise /s, 1 job | 2 jobs | numpy alternative (BLAS per node), 1 process | "
          "same words |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        runs = []
        for _ in range(args.fit_repeats):
            q = ctx.Queue()
            p = ctx.Process(target=_fit_case, args=(n, q))
            p.start()
            runs.append(q.get())
            p.join()
        words, rates = runs[0][3], [r[4] for r in runs]

        def spread(values, fmt):
            values = sorted(values)
            return (f"{format(statistics.median(values), fmt)} ({format(values[0], fmt)}-"
                    f"{format(values[-1], fmt)})")

        print(f"| {n:,} | {words} | {spread([r[0][1] for r in runs], '.1f')} | "
              f"{spread([r[0][2] for r in runs], '.1f')} | {max(r[1] for r in runs):.0f} "
              f"({max(r[2] for r in runs):.0f}) | {spread([r[1] for r in rates], ',.0f')} | "
              f"{spread([r[2] for r in rates], ',.0f')} | "
              f"{spread([r['numpy'] for r in rates], ',.0f')} | "
              f"{min(r['agree'] for r in rates):.4f} |", flush=True)

    if args.no_prediction:
        return
    size, nnz = _model_size(args.data)
    print(f"\nfitted 10,000-word model (two vocabularies with 16x16 patches, a dictionary of "
          f"{nnz:,} counts): {size:.0f} MB pickled")

    if not args.data:
        print("\n(no --data: prediction rows skipped)")
        return
    import cv2

    from spacp import AppearanceChangePredictor
    from spacp.datasets import load_nordland

    cv2.setNumThreads(1)
    data = load_nordland("nordland_854x480", data_home=args.data)
    summer, winter = list(data["summer"]), list(data["winter"])
    print("\n| superpixels | segment + describe ms | predict ms | difference ms |")
    print("|---|---|---|---|")
    for k in (1000, 2500):
        acp = AppearanceChangePredictor(random_state=0).set_params(
            segmenter__n_segments=k, vocabulary__n_words=10000)
        acp.fit(summer[:14], winter[:14])
        acp.predict(summer[14])  # mixed patches computed once, kernels compiled
        seg_desc, pred = [], []
        for _ in range(args.repeats):
            for image in summer[14:]:
                t = time.perf_counter()
                acp.descriptor_.transform(acp.segmenter_.transform(image))
                seg_desc.append(time.perf_counter() - t)
                t = time.perf_counter()
                acp.predict(image)
                pred.append(time.perf_counter() - t)
        a, b = statistics.median(seg_desc) * 1000, statistics.median(pred) * 1000
        print(f"| {k} | {a:.0f} | {b:.0f} | {b - a:.0f} |")


if __name__ == "__main__":
    main()
