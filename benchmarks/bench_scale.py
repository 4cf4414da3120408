"""The paper's full size on one machine: time and peak memory of fitting SP-ACP on 900
pairs at 854x480 with 2,500 superpixels into 10,000 words, then predicting 3,600 test
frames and matching them with SeqSLAM, at 10%, 30% and 100% of that size.

Frames come from the built-in route at 480x854, rendered lazily at 240x427 and upscaled
2x (bilinear): rendering at 480x854 directly costs about 0.4 s a frame pair, which would
dominate the run. Nothing is ever all in memory: the route renders frames when they are
accessed, prediction runs in chunks, and SeqSLAM keeps only the 32x64 thumbnails of the
predictions. Every size runs in a fresh process, so that its peak RSS is its own.

    python benchmarks/bench_scale.py [--fractions 0.1 0.3 1.0] [--n-jobs 2]
"""

import argparse
import multiprocessing as mp
import resource
import time

import numpy as np

FULL_TRAIN, FULL_TEST = 900, 3600


class _Upscaled:
    """Loader of a route condition rendered small and upscaled (picklable)."""

    def __init__(self, route, condition, size):
        self.route, self.condition, self.size = route, condition, size

    def __call__(self, k):
        import cv2

        return cv2.resize(self.route[self.condition][k], self.size[::-1],
                          interpolation=cv2.INTER_LINEAR)


def _sequence(route, condition, start, stop, size=(480, 854)):
    import importlib
    import os
    import sys

    from spacp.datasets import ImageSequence

    # the loader travels to joblib's workers, which import it by module name
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    loader = importlib.import_module("bench_scale")._Upscaled
    seq = ImageSequence(loader(route, condition, size), [f"{i:05d}" for i in range(route.n_frames)],
                        size + (3,))
    return seq[start:stop]


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _tree_rss_mb(root):
    """Current RSS of a process and all its descendants (the joblib workers), from /proc."""
    import os

    parents, rss = {}, {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/stat") as fh:
                parents[int(pid)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{pid}/statm") as fh:
                rss[int(pid)] = int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            continue
    tree, grew = {root}, True
    while grew:
        more = {p for p, pp in parents.items() if pp in tree} - tree
        grew = bool(more)
        tree |= more
    return sum(rss.get(p, 0) for p in tree) / 2**20


class _TreeMonitor:
    """The peak of _tree_rss_mb, sampled twice a second in a thread."""

    def __init__(self):
        import os
        import threading

        self.peak, self._stop = 0.0, threading.Event()
        self._root = os.getpid()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.5):
            self.peak = max(self.peak, _tree_rss_mb(self._root))

    def stop(self):
        self._stop.set()
        self._thread.join()
        return self.peak


def _case(fraction, n_jobs, queue):
    from spacp import AppearanceChangePredictor
    from spacp.metrics import precision_recall
    from spacp.place_recognition import SeqSLAM
    from spacp.datasets import make_route

    n_train, n_test = int(FULL_TRAIN * fraction), int(FULL_TEST * fraction)
    route = make_route(n_frames=n_train + n_test, image_size=(240, 427),
                       conditions=("spring", "winter"), random_state=0, lazy=True)
    X, y = _sequence(route, "spring", 0, n_train), _sequence(route, "winter", 0, n_train)
    queries = _sequence(route, "spring", n_train, n_train + n_test)
    database = _sequence(route, "winter", n_train, n_train + n_test)
    t = time.perf_counter()
    n_probe = min(10, n_train)
    for i in range(n_probe):
        X[i], y[i]
    render = (time.perf_counter() - t) / n_probe
    base = _rss_mb()
    monitor = _TreeMonitor()
    acp = AppearanceChangePredictor(n_jobs=n_jobs, random_state=0).set_params(
        segmenter__n_segments=2500, vocabulary__n_words=10000)
    t = time.perf_counter()
    acp.fit(X, y)
    fit = time.perf_counter() - t
    rss_fit = _rss_mb()
    seqslam = SeqSLAM(ds=10, n_jobs=n_jobs)
    t = time.perf_counter()
    thumbs = []
    for c in range(0, n_test, 64):  # predict in chunks; keep only the thumbnails
        thumbs.append(seqslam.transform(acp.predict(queries[c:c + 64])))
    predict = time.perf_counter() - t
    t = time.perf_counter()
    seqslam.fit(database)
    m = seqslam.match(np.concatenate(thumbs))
    match = time.perf_counter() - t
    f = precision_recall(m.score, m.index, database_places=np.arange(n_test)).max_f_score()
    n_desc = int(acp.vocabulary_source_.word_counts_.sum())
    tree_peak = monitor.stop()
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)  # so that this process can exit
    queue.put(dict(fraction=fraction, n_train=n_train, n_test=n_test, n_desc=n_desc,
                   words=int(acp.vocabulary_source_.n_words_), render=render, fit=fit,
                   predict=predict, match=match, rss_base=base, rss_fit=rss_fit,
                   rss_peak=_rss_mb(), tree_peak=tree_peak, max_f=f))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.3, 1.0])
    parser.add_argument("--n-jobs", type=int, default=2)
    args = parser.parse_args()
    ctx = mp.get_context("spawn")
    print("| size | training pairs | descriptors a condition | words | test frames | fit s "
          "| predict + thumbnails s | SeqSLAM s | total s | peak RSS MB after fit | peak RSS MB "
          "| peak RSS MB with workers | SeqSLAM ds=10 max F with prediction |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for fraction in args.fractions:
        q = ctx.Queue()
        p = ctx.Process(target=_case, args=(fraction, args.n_jobs, q))
        p.start()
        r = q.get()
        p.join(timeout=60)
        if p.is_alive():
            p.terminate()
        total = r["fit"] + r["predict"] + r["match"]
        print(f"| {fraction:.0%} | {r['n_train']} | {r['n_desc']:,} | {r['words']:,} | "
              f"{r['n_test']} | {r['fit']:.0f} | {r['predict']:.0f} | {r['match']:.1f} | "
              f"{total:.0f} | {r['rss_fit']:.0f} | {r['rss_peak']:.0f} | {r['tree_peak']:.0f} | "
              f"{r['max_f']:.3f} |",
              flush=True)
        print(f"  (rendering a frame pair: {r['render'] * 1000:.0f} ms, inside fit and predict; "
              f"RSS before fit {r['rss_base']:.0f} MB)", flush=True)


if __name__ == "__main__":
    main()
