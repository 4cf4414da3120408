"""The paper's full size on one machine: time and peak memory of fitting SP-ACP on 900
pairs at 854x480 with 2,500 superpixels into 10,000 words, then predicting 3,600 test
frames and matching them with SeqSLAM, at 10%, 30% and 100% of that size; and the fit alone
at 3x (2,700 pairs).

Frames come from the built-in route, rendered once to disk at 240x427 (PNG, in --frames;
rendering is timed apart and not part of the figures, and a second run reuses the files)
and read back upscaled 2x (bilinear) to 480x854: what the run measures is spacp's own work
on frames read from files. Nothing is ever all in memory: the frames are read when they are
accessed, fit streams the pairs, prediction runs in chunks, and SeqSLAM keeps only the
32x64 thumbnails of the predictions. Every size runs in a fresh process, so that its peak
RSS is its own; "with workers" adds the joblib workers' RSS (sampled twice a second).

    python benchmarks/bench_scale.py [--fractions 0.1 0.3 1.0] [--fit-only 3.0]
                                     [--n-jobs 2] [--frames DIR]
"""

import argparse
import multiprocessing as mp
import os
import resource
import tempfile
import time

import numpy as np

FULL_TRAIN, FULL_TEST = 900, 3600
SMALL, FULL = (240, 427), (480, 854)


class _Upscaled:
    """Loader of a rendered route frame read from its file and upscaled (picklable)."""

    def __init__(self, folder, size):
        self.folder, self.size = folder, size

    def __call__(self, k):
        import cv2

        image = cv2.cvtColor(cv2.imread(os.path.join(self.folder, f"{k:05d}.png")),
                             cv2.COLOR_BGR2RGB)
        return cv2.resize(image, self.size[::-1], interpolation=cv2.INTER_LINEAR)


def _folder(frames, n_frames, condition):
    return os.path.join(frames, f"route-{n_frames}", condition)


def _render_part(args):
    frames, n_frames, condition, start, stop = args
    from spacp._io import write_image
    from spacp.datasets import make_route

    route = make_route(n_frames=n_frames, image_size=SMALL, conditions=(condition,),
                       random_state=0, lazy=True)
    folder = _folder(frames, n_frames, condition)
    for k in range(start, stop):
        path = os.path.join(folder, f"{k:05d}.png")
        if not os.path.exists(path):  # a second run (or an interrupted one) goes on
            write_image(path, route[condition][k])


def _render(frames, n_frames, conditions, n_jobs):
    """Render the route's frames once to disk (in n_jobs processes); seconds it took."""
    t = time.perf_counter()
    step = 100
    parts = [(frames, n_frames, c, a, min(a + step, n_frames))
             for c in conditions for a in range(0, n_frames, step)]
    with mp.get_context("spawn").Pool(n_jobs) as pool:
        pool.map(_render_part, parts)
    return time.perf_counter() - t


def _sequence(frames, n_frames, condition, start, stop):
    import importlib
    import sys

    from spacp.datasets import ImageSequence

    # the loader travels to joblib's workers, which import it by module name
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    loader = importlib.import_module("bench_scale")._Upscaled
    names = [f"{i:05d}" for i in range(n_frames)]
    seq = ImageSequence(loader(_folder(frames, n_frames, condition), FULL), names, FULL + (3,))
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


def _case(fraction, n_jobs, frames, fit_only, max_samples, queue):
    from spacp import AppearanceChangePredictor
    from spacp.metrics import precision_recall
    from spacp.place_recognition import SeqSLAM

    n_train = int(FULL_TRAIN * fraction)
    n_test = 0 if fit_only else int(FULL_TEST * fraction)
    n_frames = n_train + n_test
    X, y = (_sequence(frames, n_frames, c, 0, n_train) for c in ("spring", "winter"))
    t = time.perf_counter()
    for i in range(min(10, n_train)):
        X[i], y[i]
    read = (time.perf_counter() - t) / min(10, n_train)
    base = _rss_mb()
    monitor = _TreeMonitor()
    acp = AppearanceChangePredictor(n_jobs=n_jobs, random_state=0).set_params(
        segmenter__n_segments=2500, vocabulary__n_words=10000,
        vocabulary__max_samples=max_samples)
    t = time.perf_counter()
    acp.fit(X, y)
    fit = time.perf_counter() - t
    rss_fit, fit_peak = _rss_mb(), monitor.peak
    predict = match = f = float("nan")
    if n_test:
        queries = _sequence(frames, n_frames, "spring", n_train, n_frames)
        database = _sequence(frames, n_frames, "winter", n_train, n_frames)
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
    tree_peak = monitor.stop()
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)  # so that this process can exit
    queue.put(dict(fraction=fraction, n_train=n_train, n_test=n_test,
                   n_desc=int(acp.vocabulary_source_.word_counts_.sum()),
                   n_sample=int(acp.vocabulary_source_.n_samples_fit_),
                   words=int(acp.vocabulary_source_.n_words_), read=read, fit=fit,
                   predict=predict, match=match, rss_base=base, rss_fit=rss_fit,
                   fit_peak=fit_peak, rss_peak=_rss_mb(), tree_peak=tree_peak, max_f=f))


def _row(r):
    total = r["fit"] + (0 if r["n_test"] == 0 else r["predict"] + r["match"])
    dash = "-"
    return (f"| {r['fraction']:.0%} | {r['n_train']:,} | {r['n_desc']:,} ({r['n_sample']:,}) | "
            f"{r['words']:,} | {r['n_test']:,} | {r['fit']:.0f} | "
            f"{dash if not r['n_test'] else format(r['predict'], '.0f')} | "
            f"{dash if not r['n_test'] else format(r['match'], '.1f')} | {total:.0f} | "
            f"{r['rss_peak']:,.0f} | {r['fit_peak']:,.0f} | {r['tree_peak']:,.0f} | "
            f"{dash if not r['n_test'] else format(r['max_f'], '.3f')} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fractions", type=float, nargs="*", default=[0.1, 0.3, 1.0])
    parser.add_argument("--fit-only", type=float, nargs="*", default=[3.0],
                        help="sizes (fractions of the full size) of which only fit is run")
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--max-samples", type=int, default=1_000_000,
                        help="the vocabularies' max_samples (0: None, every descriptor)")
    parser.add_argument("--frames", default=os.path.join(tempfile.gettempdir(),
                                                         "spacp-bench-scale-frames"),
                        help="folder of the rendered frames (made once, then reused)")
    args = parser.parse_args()
    cases = [(f, False) for f in args.fractions] + [(f, True) for f in args.fit_only]
    for fraction, fit_only in cases:
        n = int(FULL_TRAIN * fraction) + (0 if fit_only else int(FULL_TEST * fraction))
        seconds = _render(args.frames, n, ("spring", "winter"), args.n_jobs)
        print(f"rendered the route of {n:,} frames to {args.frames} in {seconds:.0f} s "
              "(not part of the figures)", flush=True)
    print("| size | training pairs | descriptors a condition (tree sample) | words | test "
          "frames | fit s | predict + thumbnails s | SeqSLAM s | total s | peak RSS MB | "
          "peak MB during fit, with workers | peak MB with workers | SeqSLAM ds=10 max F "
          "with prediction |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    ctx = mp.get_context("spawn")
    for fraction, fit_only in cases:
        q = ctx.Queue()
        p = ctx.Process(target=_case, args=(fraction, args.n_jobs, args.frames, fit_only,
                                           args.max_samples or None, q))
        p.start()
        r = q.get()
        p.join(timeout=60)
        if p.is_alive():
            p.terminate()
        print(_row(r), flush=True)
        print(f"  (reading a frame pair: {r['read'] * 1000:.0f} ms, inside fit and predict; "
              f"RSS before fit {r['rss_base']:.0f} MB)", flush=True)


if __name__ == "__main__":
    main()
