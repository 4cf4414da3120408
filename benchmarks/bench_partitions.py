"""How much a vocabulary's partition depends on its seed (issue 23), and whether a
better-converged k-means makes it depend less.

Describes the source frames of a fold's training pairs as ``default_predictor`` does
(``bench_seed_lottery.py``'s folds: ``--fold F --pairs N``, the N pairs just before the
fold), then fits the source vocabulary (the default's word count) with seeds 0-4 under
k-means variants, and prints a table: the mean squared distance of a descriptor to its
word's centre (the tree's inertia), and the adjusted Rand index between the seeds' words
of every descriptor (1: the same partition; 0: no more alike than chance), over the
leaves and over the root's split alone, with the median fit time.

Variants: spacp's k-means (k-means++ seeding, at most ``max_iter=20`` Lloyd iterations on
at most 20,000 of a node's points), 100 iterations, Lloyd on every point of a node, both,
and greedy k-means++ seeding (the best of ``2 + log(k)`` candidates a centre, as
scikit-learn's ``KMeans`` seeds; written here, spacp does not ship it)::

    python benchmarks/bench_partitions.py [--data DIR] [--fold 2] [--pairs 300]
"""

import argparse
import time
from pathlib import Path

import numpy as np
from bench_seed_lottery import _default_data, load_fold, training_pairs
from numba import njit

import spacp._kmeans as K
import spacp.vocabulary as V


@njit(cache=True)
def _greedy_kmeanspp(X, k, uniforms, trials, C):
    """k-means++ seeding keeping, for every centre, the best of ``trials`` candidates
    (the one that lowers the potential most), as scikit-learn's greedy k-means++."""
    n = X.shape[0]
    C[0] = X[min(int(uniforms[0, 0] * n), n - 1)]
    d2 = np.empty(n)
    for i in range(n):
        d2[i] = K._sqdist(X, i, C, 0)
    cand = np.empty(n)
    best_d = np.empty(n)
    for c in range(1, k):
        total = d2.sum()
        best_pot, best_pick = np.inf, 0
        for t in range(trials):
            pick = K._pick(d2, uniforms[c, t] * total)
            C[c] = X[pick]
            pot = 0.0
            for i in range(n):
                cand[i] = min(K._sqdist(X, i, C, c), d2[i])
                pot += cand[i]
            if pot < best_pot:
                best_pot, best_pick = pot, pick
                best_d[:] = cand
        C[c] = X[best_pick]
        d2[:] = best_d


def _greedy_kmeans(X, k, rng, max_iter, tol=1e-4):
    """spacp's node k-means (spacp._kmeans.kmeans) with greedy seeding."""
    sample = X if len(X) <= K._SAMPLE else X[np.sort(rng.choice(len(X), K._SAMPLE,
                                                                replace=False))]
    C = np.empty((k, X.shape[1]), np.float32)
    trials = 2 + int(np.log(k))
    _greedy_kmeanspp(sample, k, rng.random((k, trials)), trials, C)
    iterations = K._lloyd(sample, C, max_iter, tol)
    labels = np.empty(len(X), np.int64)
    K._assign(X, C, labels)
    used = np.unique(labels)
    remap = np.full(k, -1)
    remap[used] = np.arange(len(used))
    return C[used], remap[labels], iterations


VARIANTS = {  # name: (Lloyd sample, max_iter, node k-means)
    "spacp (20,000 points, 20 iterations)": (K._SAMPLE, 20, K.kmeans),
    "100 iterations": (K._SAMPLE, 100, K.kmeans),
    "every point of a node": (10**12, 20, K.kmeans),
    "every point, 100 iterations": (10**12, 100, K.kmeans),
    "greedy k-means++ seeding": (K._SAMPLE, 20, _greedy_kmeans),
}


def describe(data, fold, pairs):
    """The source descriptors of the fold's training pairs and the default's word count."""
    from spacp.experiments import default_predictor

    S, _, train, test, _ = load_fold(data, fold)
    idx = training_pairs(train, test, pairs)
    acp = default_predictor(S[0].shape, len(idx))
    images = [S[i] for i in idx]
    segmentations = acp.segmenter.fit(images).transform(images)
    features = acp.descriptor.fit(segmentations).transform(segmentations)
    X = np.concatenate([np.asarray(getattr(f, "descriptors", f), np.float32) for f in features])
    return X, acp.get_params()["vocabulary__n_words"]


def measure(X, n_words, seeds, variant):
    from sklearn.metrics import adjusted_rand_score

    from spacp import HierarchicalVocabulary

    sample, max_iter, kmeans = VARIANTS[variant]
    saved = K._SAMPLE, V.kmeans
    K._SAMPLE, V.kmeans = sample, kmeans
    try:
        leaves, roots, inertia, seconds = [], [], [], []
        for seed in seeds:
            t = time.perf_counter()
            voc = HierarchicalVocabulary(n_words=n_words, max_iter=max_iter,
                                         random_state=seed).fit(X)
            seconds.append(time.perf_counter() - t)
            words = voc.predict(X)
            leaves.append(words)
            inertia.append(float(((X - voc.cluster_centers_[words]) ** 2).sum()) / len(X))
            first = voc.node_first_child_[0]
            top = voc.node_centers_[first:first + voc.node_n_children_[0]]
            roots.append(np.argmin(((X[:, None, :] - top[None]) ** 2).sum(-1), axis=1))
    finally:
        K._SAMPLE, V.kmeans = saved
    pairs = [(i, j) for i in range(len(seeds)) for j in range(i + 1, len(seeds))]
    ari = [adjusted_rand_score(leaves[i], leaves[j]) for i, j in pairs]
    top = [adjusted_rand_score(roots[i], roots[j]) for i, j in pairs]
    return {"inertia": float(np.mean(inertia)), "inertia_spread": float(np.ptp(inertia)),
            "ari": float(np.mean(ari)), "ari_min": float(np.min(ari)),
            "root_ari": float(np.mean(top)), "root_ari_min": float(np.min(top)),
            "seconds": float(np.median(seconds))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--fold", type=int, default=2)
    p.add_argument("--pairs", type=int, default=300)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    a = p.parse_args(argv)
    data = a.data or _default_data()
    if not Path(data).is_dir():
        p.error(f"no frames in {data}: run `spacp fetch nordland` first, or give --data")
    if len(a.seeds) < 2:
        p.error("--seeds needs at least two seeds to compare")
    X, n_words = describe(data, a.fold, a.pairs)
    print(f"fold {a.fold}, {a.pairs} pairs: {len(X):,} source descriptors, {n_words:,} words, "
          f"seeds {a.seeds}")
    print("| k-means of a node | inertia (mean, spread) | ARI of the words (mean, min) | "
          "ARI of the root's split (mean, min) | fit s (median) | time vs spacp |")
    print("|---|---|---|---|---|---|")
    base = None
    for variant in VARIANTS:
        r = measure(X, n_words, a.seeds, variant)
        base = base or r["seconds"]
        print(f"| {variant} | {r['inertia']:.4f}, {r['inertia_spread']:.4f} | "
              f"{r['ari']:.3f}, {r['ari_min']:.3f} | {r['root_ari']:.3f}, "
              f"{r['root_ari_min']:.3f} | {r['seconds']:.1f} | {r['seconds'] / base:.2f} |",
              flush=True)


if __name__ == "__main__":
    main()
