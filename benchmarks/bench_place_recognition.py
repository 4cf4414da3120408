"""Place recognition: SeqSLAM, BRIEF-Gist and FAB-MAP speed, and the baselines on the real
Nordland 64x32 frames without prediction (summer database, winter queries).

SeqSLAM runs in a fresh child process per size, so that its peak RSS is its own.

    python benchmarks/bench_place_recognition.py [--sizes 1000 3000 10000] [--data DIR]
"""

import argparse
import multiprocessing as mp
import os
import statistics
import time

import numpy as np


def _frames(n, seed=0):
    """n random-walk 32x64 grey frames (consecutive frames similar), uint8."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (n // 20 + 2, 32, 64)).astype(np.float32)
    t = np.linspace(0, len(base) - 1.001, n)
    i = t.astype(int)
    w = (t - i)[:, None, None]
    frames = base[i] * (1 - w) + base[i + 1] * w
    return np.clip(frames + rng.normal(0, 8, frames.shape), 0, 255).astype(np.uint8)


def _rss_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _Peak:
    """The peak of this process's current RSS, sampled every 20 ms in a thread (the
    high-water mark of getrusage would include the making of the frames)."""

    def __init__(self):
        import threading

        self.peak, self._stop = _rss_mb(), threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, _rss_mb())

    def stop(self):
        self._stop.set()
        self._thread.join()
        return max(self.peak, _rss_mb())


def _seqslam_case(n, ds, queue):
    import gc

    from spacp.place_recognition import SeqSLAM

    db, q = list(_frames(n)), list(_frames(n, seed=1))
    SeqSLAM(ds=ds).fit(db[:50]).predict(q[:50])  # compile
    gc.collect()
    base = _rss_mb()  # the frames (and the libraries)
    peak = _Peak()
    t = time.perf_counter()
    SeqSLAM(ds=ds, n_jobs=2).fit(db).predict(q)
    queue.put((time.perf_counter() - t, peak.stop(), base))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2700, 3000, 10000])
    parser.add_argument("--data", default=os.environ.get("SPACP_DATA"))
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs per SeqSLAM size up to 3,000 (one above)")
    parser.add_argument("--seqslam-only", action="store_true")
    args = parser.parse_args()
    ctx = mp.get_context("spawn")

    print("| SeqSLAM, database = queries | ds | seconds, median (min-max), 2 threads "
          "| peak RSS MB (before: the frames) | above the frames MB |")
    print("|---|---|---|---|---|")
    for n in args.sizes:
        runs = []
        for _ in range(args.repeats if n <= 3000 else 1):
            q = ctx.Queue()
            p = ctx.Process(target=_seqslam_case, args=(n, 10, q))
            p.start()
            runs.append(q.get())
            p.join()
        secs = [r[0] for r in runs]
        peak, base = max(r[1] for r in runs), max(r[2] for r in runs)
        print(f"| {n:,} x {n:,} | 10 | {statistics.median(secs):.2f} ({min(secs):.2f}-"
              f"{max(secs):.2f}) | {peak:.0f} ({base:.0f}) | {peak - base:.0f} |", flush=True)
    if args.seqslam_only:
        return

    from spacp.datasets import make_route
    from spacp.place_recognition import BriefGist, FabMap
    from spacp.place_recognition.brief_gist import hamming_distances

    route = make_route(n_frames=1000, image_size=(120, 214), conditions=("summer",), random_state=0)
    images = list(route["summer"])
    bg = BriefGist()
    bg.transform(images[:10])
    times = []
    for _ in range(3):
        t = time.perf_counter()
        bg.transform(images)
        times.append(time.perf_counter() - t)
    print(f"\nBRIEF-Gist descriptors: {len(images) / statistics.median(times):,.0f} images/s "
          f"(120x214 frames)")
    rng = np.random.default_rng(0)
    A = rng.integers(0, 256, (10000, 96), dtype=np.uint8)
    t = time.perf_counter()
    hamming_distances(A, A)
    print(f"BRIEF-Gist matching 10,000 x 10,000: {time.perf_counter() - t:.1f} s")
    t = time.perf_counter()
    fm = FabMap(n_words=1024, random_state=0).fit(images)
    t_fit = time.perf_counter() - t
    t = time.perf_counter()
    fm.decision_function(images)
    print(f"FAB-MAP on 1,000 images: training {t_fit:.1f} s, 1,000 queries {time.perf_counter() - t:.1f} s")

    if not args.data:
        print("\n(no --data: baselines skipped)")
        return
    from spacp.datasets import load_nordland
    from spacp.metrics import precision_recall
    from spacp.place_recognition import SeqSLAM

    d = load_nordland("nordland_64x32", data_home=args.data, frames=range(17, 1800))
    summer, winter = list(d["summer"]), list(d["winter"])
    n = len(summer)
    print(f"\nBaselines without prediction: Nordland 64x32, {n} frames, summer database, winter "
          "queries, tolerance 5 frames, every query in the recall")
    print("| matcher | max F | recall at 100% precision |")
    print("|---|---|---|")
    for ds in (2, 4, 6, 10, 20):
        m = SeqSLAM(ds=ds, n_jobs=2).fit(summer).predict(winter)
        c = precision_recall(m.score, m.index, database_places=np.arange(n))
        print(f"| SeqSLAM ds={ds} | {c.max_f_score():.3f} | {c.recall_at_precision(1.0):.3f} |")
    c = precision_recall(BriefGist().fit(summer).decision_function(winter))
    print(f"| BRIEF-Gist | {c.max_f_score():.3f} | {c.recall_at_precision(1.0):.3f} |")
    fm = FabMap(n_words=1024, image_width=0, random_state=0).fit(summer)
    c = precision_recall(fm.decision_function(winter))
    print(f"| FAB-MAP (vocabulary and tree from summer) | {c.max_f_score():.3f} | {c.recall_at_precision(1.0):.3f} |")


if __name__ == "__main__":
    main()
