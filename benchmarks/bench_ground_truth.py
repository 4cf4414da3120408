"""Ground truth and metrics at the size of a whole ride: the time of building every form
of :class:`spacp.metrics.GroundTruth` and of scoring with it, median of --repeats runs, and
the peak RSS of the process (nothing is an (n_query, n_database) matrix but the
similarity matrices the Recall@K row is given); and a VPR_Tutorial GT.npz of 20,000 x
20,000 read block by block against numpy's whole read (time and traced peak).

    python benchmarks/bench_ground_truth.py [--repeats 3]
"""

import argparse
import resource
import time

import numpy as np


def _median_seconds(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main(argv=None):
    from spacp.metrics import GroundTruth, precision_recall, recall_at_k

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    n_ride = 35_768  # the whole Nordland ride at 1 frame a second
    index = np.clip(np.arange(n_ride) + rng.integers(-8, 9, n_ride), 0, n_ride - 1)
    score = rng.random(n_ride)
    xy_q, xy_d = rng.uniform(0, 5000, (50_000, 2)), rng.uniform(0, 5000, (50_000, 2))
    ll_q = np.c_[40.44 + rng.uniform(0, 0.045, 50_000), -80.0 + rng.uniform(0, 0.06, 50_000)]
    ll_d = np.c_[40.44 + rng.uniform(0, 0.045, 50_000), -80.0 + rng.uniform(0, 0.06, 50_000)]
    S = rng.random((3000, 3000))
    lists = [np.flatnonzero(np.abs(np.arange(3000) - i) <= 5) for i in range(3000)]
    rows = [
        ("GroundTruth.aligned(200,000, tolerance=5)",
         lambda: GroundTruth.aligned(200_000, tolerance=5)),
        ("from_positions, 50,000 x 50,000 x/y, 25 m",
         lambda: GroundTruth.from_positions(xy_q, xy_d, 25)),
        ("from_positions, 50,000 x 50,000 lat/lon, 25 m",
         lambda: GroundTruth.from_positions(ll_q, ll_d, 25, metric="haversine")),
        ("precision_recall(score, index), 35,768 queries",
         lambda: precision_recall(score, index, n_database=n_ride)),
        ("precision_recall(S), 3,000 x 3,000, lists",
         lambda: precision_recall(S, ground_truth=lists)),
        ("recall_at_k(S, (1, 5, 10)), 3,000 x 3,000, aligned",
         lambda: recall_at_k(S, (1, 5, 10))),
    ]
    print("| what | median s |")
    print("|---|---|")
    for name, fn in rows:
        print(f"| {name} | {_median_seconds(fn, args.repeats):.2f} |")
    _gt_npz_rows(args.repeats)
    print(f"\npeak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


def _gt_npz_rows(repeats):
    """A VPR_Tutorial GT.npz of 20,000 x 20,000 booleans (400 MB, tolerance 5 along the
    diagonal), read as spacp reads it (a block at a time) and as numpy would (the whole
    matrices, then the matrix form): median seconds and the traced peak of each."""
    import tempfile
    import tracemalloc
    from pathlib import Path

    from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth
    from spacp.metrics import GroundTruth

    n = 20_000
    i = np.arange(n)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "GT.npz"
        np.savez_compressed(path, GThard=np.abs(i[:, None] - i[None, :]) <= 5)

        def whole():
            with np.load(path) as data:
                return GroundTruth.from_matrix(data["GThard"].T)

        print("\n| GT.npz, 20,000 x 20,000 | median s | traced peak MB |")
        print("|---|---|---|")
        times = {}
        for name, fn in (("spacp (a block at a time)",
                          lambda: read_vpr_tutorial_ground_truth(path)),
                         ("numpy's whole read + from_matrix", whole)):
            times[name] = _median_seconds(fn, repeats)
            tracemalloc.start()
            fn()
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            print(f"| {name} | {times[name]:.2f} | {peak / 2**20:.0f} |")
        spacp_s, numpy_s = times.values()
        print(f"\nspacp / numpy time: {spacp_s / numpy_s:.2f}")


if __name__ == "__main__":
    main()
