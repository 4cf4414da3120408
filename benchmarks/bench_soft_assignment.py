"""The cost of the soft assignment (``AppearanceChangePredictor(n_neighbors=k)``): the
exact search of a superpixel's nearest words (``HierarchicalVocabulary.kneighbors``)
against scikit-learn's ``NearestNeighbors(algorithm="brute")`` and the tree's greedy
descent (``predict``), and a whole prediction with k = 1 (the paper's) and k > 1.

The vocabulary is fitted on the descriptors of real Nordland 64x32 frames (``spacp fetch
nordland``, or ``--data DIR``), ``--words`` words, and searched with the descriptors of
400-superpixel frames; the predictions are those of ``default_predictor`` fitted on
``--pairs`` pairs. Every time is the median of ``--repeats`` runs on this machine, printed
with its ratio to the descent (search) or to k = 1 (prediction).

    python benchmarks/bench_soft_assignment.py [--data DIR] [--words 6561] [--pairs 300]
        [--neighbors 3 9] [--repeats 5]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np


def _median_seconds(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None):
    from joblib import Memory
    from sklearn.neighbors import NearestNeighbors

    from spacp import HierarchicalVocabulary
    from spacp._image_features import _features
    from spacp.datasets import data_home, load_aligned
    from spacp.experiments import default_predictor

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--words", type=int, default=6561)
    p.add_argument("--pairs", type=int, default=300)
    p.add_argument("--neighbors", type=int, nargs="+", default=[3, 9])
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args(argv)
    data = a.data or Path(data_home()) / "nordland_64x32"
    ds = load_aligned(data)
    S, W = list(ds["summer"]), list(ds["winter"])
    train = list(range(0, min(len(S), 2 * a.pairs), 2))[:a.pairs]
    queries = S[1:2 * 50:2]  # 50 frames not trained on
    acp = default_predictor(S[0].shape, len(train), random_state=0, n_jobs=1)
    acp.fit([S[i] for i in train], [W[i] for i in train])

    # the search: every query frame's descriptors, one vocabulary of --words words
    feats = [_features(acp.segmenter_, acp.descriptor_, Memory(None, verbose=0), q)
             for q in queries]
    D = np.concatenate([f.descriptors for f in feats]).astype(np.float32)
    train_d = np.concatenate([
        _features(acp.segmenter_, acp.descriptor_, Memory(None, verbose=0), S[i]).descriptors
        for i in train]).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=a.words, random_state=0).fit(train_d)
    print(f"{len(D):,} query descriptors ({len(queries)} frames), {voc.n_words_:,} words, "
          f"{D.shape[1]} dimensions; medians of {a.repeats}")
    descent = _median_seconds(lambda: voc.predict(D), a.repeats)
    rows = [("greedy descent (predict)", 1, descent)]
    nn = NearestNeighbors(algorithm="brute").fit(voc.cluster_centers_)
    for k in a.neighbors:
        rows.append(("kneighbors (spacp, exact)", k,
                     _median_seconds(lambda: voc.kneighbors(D, k), a.repeats)))
        rows.append(("NearestNeighbors(brute).kneighbors", k,
                     _median_seconds(lambda: nn.kneighbors(D, k), a.repeats)))
    print("| search | k | ms a frame | vs descent |\n|---|---|---|---|")
    for name, k, t in rows:
        print(f"| {name} | {k} | {1000 * t / len(queries):.2f} | {t / descent:.1f} |")

    # a whole prediction of the frames, the default's members
    base = None
    print(f"\n| prediction ({acp.n_vocabularies} members, {len(train)} pairs) | ms a frame "
          "| vs k = 1 |\n|---|---|---|")
    for k in [1] + list(a.neighbors):
        acp.set_params(n_neighbors=k)
        t = _median_seconds(lambda: acp.predict(queries), a.repeats)
        base = base or t
        print(f"| n_neighbors={k} | {1000 * t / len(queries):.2f} | {t / base:.2f} |")


if __name__ == "__main__":
    main()
