"""What members cost: fit and predict time of ``AppearanceChangePredictor(n_vocabularies=K)``
against one member, on real Nordland 64x32 pairs, medians of repeated runs in one process
(the ratio to K = 1 is the number to quote: the machine is shared).

The predictor is ``default_predictor`` for the pairs (400 superpixels, words at the paper's
ratio, mass 0.75) with ``n_vocabularies=K``; it is fitted on the first ``--pairs`` pairs and
predicts the next ``--queries`` summer frames. The superpixels and descriptors are computed
once whatever K (both passes share them), so a member adds its k-means trees, its second
pass (quantising, word patches, counts) and its quantising and painting at prediction.

    python benchmarks/bench_members.py [--data DIR] [--pairs 600] [--queries 200]
        [--members 1 2 3] [--repeats 3] [--n-jobs 2]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_seed_lottery import _default_data


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--pairs", type=int, default=600)
    p.add_argument("--queries", type=int, default=200)
    p.add_argument("--members", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--n-jobs", type=int, default=2)
    a = p.parse_args(argv)
    data = a.data or _default_data()
    if not Path(data).is_dir():
        p.error(f"no frames in {data}: run `spacp fetch nordland` first, or give --data")
    from spacp.datasets import load_aligned
    from spacp.experiments import default_predictor

    ds = load_aligned(data)
    S, W = ds["summer"], ds["winter"]
    if a.pairs + a.queries > len(S):
        p.error(f"{data} holds {len(S)} pairs, fewer than --pairs + --queries")
    X, y = [S[i] for i in range(a.pairs)], [W[i] for i in range(a.pairs)]
    queries = [S[i] for i in range(a.pairs, a.pairs + a.queries)]
    warm = default_predictor(S[0].shape, 20, random_state=0, n_jobs=a.n_jobs)
    warm.fit(X[:20], y[:20]).predict(queries[:4])  # compiled kernels, workers: not timed
    times = {k: {"fit": [], "predict": []} for k in a.members}
    for _ in range(a.repeats):  # interleaved, so that the load of the machine is shared
        for k in a.members:
            acp = default_predictor(S[0].shape, a.pairs, random_state=0, n_jobs=a.n_jobs)
            acp.set_params(n_vocabularies=k)
            t = time.perf_counter()
            acp.fit(X, y)
            times[k]["fit"].append(time.perf_counter() - t)
            t = time.perf_counter()
            acp.predict(queries)
            times[k]["predict"].append(time.perf_counter() - t)
    params = acp.get_params()
    print(f"{a.pairs} pairs, {a.queries} queries, {params['segmenter__n_segments']} superpixels,"
          f" {params['vocabulary__n_words']} words, medians of {a.repeats}, n_jobs={a.n_jobs}")
    print("| members | fit s | fit / one member | predict s | predict / one member |")
    print("|---|---|---|---|---|")
    base = {w: statistics.median(times[a.members[0]][w]) for w in ("fit", "predict")}
    for k in a.members:
        fit, pred = (statistics.median(times[k][w]) for w in ("fit", "predict"))
        print(f"| {k} | {fit:.1f} | {fit / base['fit']:.2f} | {pred:.2f} | "
              f"{pred / base['predict']:.2f} |")


if __name__ == "__main__":
    main()
