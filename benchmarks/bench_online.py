"""OnlineSeqSLAM: per-frame latency and memory on a stream, agreement with the batch on the
real Nordland frames, and the paper's deployment (a map translated once, a live stream).

    python benchmarks/bench_online.py latency [--sizes 1000 10000 35768] [--threads 1 2]
    python benchmarks/bench_online.py memory [--frames 20000] [--size 1000]
    python benchmarks/bench_online.py agreement [--data DIR]
    python benchmarks/bench_online.py deployment [--data DIR] [--model PATH]

latency: one child process per (database size, threads), synthetic patch-normalised
features (timing does not depend on the values), the median over --frames frames after
a warm-up, beside the time of merely reading the database's features once (the memory
floor of one frame: every frame compares against every database frame).
memory: the process's RSS and the matcher's held bytes every 1,000 frames of a long
stream. agreement: the whole shared route, summer database, winter stream, both
enhancement axes. deployment: SP-ACP (the library's default_predictor) fitted on the
first half of the frames (summer -> winter), the second half's summer frames translated
once as the map, its winter frames streamed; --model reuses (or writes) the fitted model.
"""

import argparse
import multiprocessing as mp
import os
import time
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent


def _default_data():
    env = os.environ.get("SPACP_DATA")
    root = Path(env) if env else _HERE.parent.parent / "shared" / "data"
    return root / "nordland_64x32"


def _rss_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _synthetic_map(n, seed=0):
    """An OnlineSeqSLAM whose database is n synthetic 32x64 feature rows (the values of
    patch-normalised thumbnails: 119..135), without computing features of n images."""
    from spacp.place_recognition import OnlineSeqSLAM

    rng = np.random.default_rng(seed)
    online = OnlineSeqSLAM()
    online.database_features_ = rng.integers(119, 136, (n, 2048), dtype=np.uint8)
    online.n_database_ = n
    online.feature_settings_ = online._feature_settings()
    online.frame_shape_ = np.array([32, 64], np.int64)
    return online


def _latency_child(n, threads, frames, queue):
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    from numba import njit

    online = _synthetic_map(n)
    online.set_params(n_jobs=threads).reset()
    rng = np.random.default_rng(1)
    stream = rng.integers(0, 256, (frames + 30, 32, 64), dtype=np.uint8)
    online.update_many(list(stream[:30]))  # warm-up (compiled kernels from the cache)
    rss0 = _rss_mb()
    times, cpu = [], []
    for f in stream[30:]:
        t, c = time.perf_counter(), time.process_time()
        online.update(f)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    growth = _rss_mb() - rss0

    @njit(cache=False, nogil=True)
    def read(R):  # every byte of the database, once: the floor of a frame
        x = np.uint8(0)
        for i in range(R.shape[0]):
            for k in range(R.shape[1]):
                x |= R[i, k]
        return x

    R = online.database_features_
    read(R)
    floor = []
    for _ in range(20):
        t = time.perf_counter()
        read(R)
        floor.append(time.perf_counter() - t)
    queue.put({"n": n, "threads": threads, "ms": 1000 * float(np.median(times)),
               "cpu_ms": 1000 * float(np.median(cpu)),
               "p90": 1000 * float(np.percentile(times, 90)),
               "floor_ms": 1000 * float(np.median(floor)),
               "database_mb": R.nbytes / 2**20, "stream_mb": online.stream_nbytes() / 2**20,
               "rss_growth_mb": growth, "parts": _parts(online, stream[0])})


def _parts(online, frame):
    """The median ms of a frame's steps: features, differences, enhancement, search."""
    from spacp.place_recognition import _online_kernels as k

    n = len(online._db)
    q = online._features_of([frame])[0]
    sad, col = online._sad[0], online._dd[0]
    steps = {"features": lambda: online._features_of([frame]),
             "differences": lambda: online._threads(k.sad_column, n, online._db, q, sad),
             "enhancement": lambda: online._threads(k.enhance_column, n, sad, 5, col[:n]),
             "search": lambda: online._search(online._n_decided - 1)}
    out = {}
    for name, step in steps.items():
        times = []
        for _ in range(15):
            t = time.perf_counter()
            step()
            times.append(time.perf_counter() - t)
        out[name] = 1000 * float(np.median(times))
    return out


def run_latency(sizes, threads, frames):
    ctx = mp.get_context("spawn")
    rows = []
    for n in sizes:
        for k in threads:
            q = ctx.Queue()
            p = ctx.Process(target=_latency_child, args=(n, k, frames, q))
            p.start()
            rows.append(q.get())
            p.join()
            r = rows[-1]
            print(f"  {n} frames, {k} thread(s): {r['ms']:.2f} ms a frame", flush=True)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("\n| database frames | threads | ms a frame (median) | p90 | CPU ms a frame "
          "(median, all threads) | features / "
          "differences / enhancement / search ms | read the database once (floor) ms | "
          "database MB | held for the stream MB | RSS growth over the stream MB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        parts = " / ".join(f"{v:.2f}" for v in r["parts"].values())
        print(f"| {r['n']:,} | {r['threads']} | {r['ms']:.2f} | {r['p90']:.2f} | "
              f"{r['cpu_ms']:.2f} | {parts} | "
              f"{r['floor_ms']:.2f} | {r['database_mb']:.1f} | {r['stream_mb']:.2f} | "
              f"{r['rss_growth_mb']:+.1f} |")
    return rows


def run_memory(n, frames):
    from spacp.place_recognition import OnlineSeqSLAM  # noqa: F401 (imported before the map)

    rss_start = _rss_mb()
    online = _synthetic_map(n)
    online.reset()
    rng = np.random.default_rng(2)
    block = rng.integers(0, 256, (1000, 32, 64), dtype=np.uint8)
    rows = []
    online.update_many(list(block[:100]))
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    for done in range(1000, frames + 1, 1000):
        online.update_many(list(block))
        rows.append((done, _rss_mb() - rss0, online.stream_nbytes() / 2**20))
    seconds = time.perf_counter() - t0
    above = _rss_mb() - rss_start - online.database_features_.nbytes / 2**20
    print(f"\n{frames:,} frames against {n:,} database frames in {seconds:.0f} s; the "
          f"process's RSS above what it held before the map, minus the map's features: "
          f"{above:.1f} MB (the stream's rings, the compiled kernels, a block of 1,000 "
          "frames being fed)")
    print("| frames streamed | RSS growth MB | held for the stream MB |")
    print("|---|---|---|")
    for done, growth, held in rows[:: max(1, len(rows) // 10)] + [rows[-1]]:
        print(f"| {done:,} | {growth:+.2f} | {held:.3f} |")
    return rows


def _max_f(m, n_db):
    from spacp.metrics import precision_recall

    return float(precision_recall(m.score, m.index, tolerance=5,
                                  database_places=np.arange(n_db)).max_f_score())


def _r_at_1(m, n_q, tolerance=5):
    """The fraction of queries whose single best match lies within the tolerance."""
    return float(np.mean((m.index >= 0) & (np.abs(m.index - np.arange(n_q)) <= tolerance)))


def _online(online, frames):
    from spacp.place_recognition import OnlineMatches

    online.reset()
    t = time.perf_counter()
    parts = [online.update(f) for f in frames]
    parts.append(online.finish())
    return OnlineMatches.concatenate(parts), (time.perf_counter() - t) / len(frames)


def run_agreement(data):
    from spacp.datasets import load_aligned
    from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM

    ds = load_aligned(data)
    summer, winter = list(ds["summer"]), list(ds["winter"])
    n = len(summer)
    print(f"\n{n} summer frames as the database, the {n} winter frames as the stream")
    print("| enhance | matches identical | max F batch | max F online | difference | "
          "score difference (median, max) |")
    print("|---|---|---|---|---|---|")
    out = []
    for enhance in ("database", "queries", "both"):
        batch = SeqSLAM(enhance=enhance).fit(summer).predict(winter)
        m, _ = _online(OnlineSeqSLAM(enhance=enhance).fit(summer), winter)
        same = int(np.sum(m.index == batch.index))
        fb, fo = _max_f(batch, n), _max_f(m, n)
        d = np.abs(m.score - batch.score)
        print(f"| {enhance} | {same} / {n} | {fb:.4f} | {fo:.4f} | {fo - fb:+.4f} | "
              f"{np.nanmedian(d):.4f}, {np.nanmax(d):.4f} |")
        out.append((enhance, same, fb, fo))
    return out


def run_deployment(data, model_path):
    import spacp
    from spacp.datasets import load_aligned
    from spacp.experiments import default_predictor
    from spacp.metrics import recall_at_k
    from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM

    ds = load_aligned(data)
    S, W = ds["summer"], ds["winter"]
    n = len(S)
    h = n // 2
    model_path = Path(model_path)
    t = time.perf_counter()
    if model_path.is_file():
        acp = spacp.load(model_path)
        # a file from another default (one member, say) is not this benchmark's model
        want = default_predictor(S.image_shape, h, random_state=0).get_params()
        have = acp.get_params()
        differ = {k: (have.get(k), v) for k, v in want.items()
                  if not hasattr(v, "get_params") and k not in ("memory", "n_jobs", "verbose")
                  and have.get(k) != v}
        print(f"model {model_path} reused ({acp.n_vocabularies} member"
              f"{'s' if acp.n_vocabularies > 1 else ''})")
        if differ:
            print("warning: it is not the model this benchmark fits now (" + ", ".join(
                f"{k}={a!r}, default {b!r}" for k, (a, b) in sorted(differ.items()))
                + "); delete it or give another --model to measure the default")
    else:
        acp = default_predictor(S.image_shape, h, random_state=0)
        acp.fit(S[0:h], W[0:h])
        spacp.save(acp, model_path)
        print(f"model fitted on frames 0..{h - 1} in {time.perf_counter() - t:.0f} s, "
              f"written to {model_path}")
    t = time.perf_counter()
    map_frames = acp.predict(list(S[h:n]))  # the map: translated once
    print(f"map translated once: {n - h} frames in {time.perf_counter() - t:.0f} s")
    summer, winter = list(S[h:n]), list(W[h:n])
    nq = len(winter)
    rows = []
    online = OnlineSeqSLAM().fit(map_frames)
    m_on, per_frame = _online(online, winter)
    batch = SeqSLAM().fit(map_frames)
    m_b = batch.predict(winter)
    direct = SeqSLAM().fit(summer)
    m_d = direct.predict(winter)
    swapped = SeqSLAM().fit(winter)  # the other direct way: winter map, summer stream
    m_s = swapped.predict(summer)
    trailing, _ = _online(OnlineSeqSLAM(trajectory="trailing").fit(map_frames), winter)
    lib_r1 = {"batch, translated map": recall_at_k(batch.decision_function(winter), k=(1,))[1],
              "batch, direct (summer map)": recall_at_k(direct.decision_function(winter),
                                                        k=(1,))[1],
              "batch, direct swapped (winter map, summer stream)": recall_at_k(
                  swapped.decision_function(summer), k=(1,))[1]}
    # the other way of using a prediction: the real winter frames the map, the summer
    # frames translated one by one the stream, enhanced along it (the predicted sequence)
    q_on, _ = _online(OnlineSeqSLAM(enhance="queries").fit(winter), map_frames)
    q_b = SeqSLAM(enhance="queries").fit(winter).predict(map_frames)
    for name, m in (("online, translated map (centred)", m_on),
                    ("online, translated stream, winter map (enhance=queries)", q_on),
                    ("batch, translated stream, winter map (enhance=queries)", q_b),
                    ("online, translated map (trailing)", trailing),
                    ("batch, translated map", m_b), ("batch, direct (summer map)", m_d),
                    ("batch, direct swapped (winter map, summer stream)", m_s)):
        rows.append((name, _max_f(m, nq), _r_at_1(m, nq), lib_r1.get(name)))
    print(f"\nSP-ACP fitted on frames 0..{h - 1}; map = frames {h}..{n - 1} summer, "
          f"translated; stream = their {nq} winter frames; tolerance 5 frames; online "
          f"{1000 * per_frame:.2f} ms a frame")
    print("| matcher | max F | R@1 (single best match) | R@1 (recall_at_k) |")
    print("|---|---|---|---|")
    for name, f, r1, lib in rows:
        print(f"| {name} | {f:.4f} | {r1:.4f} | {'' if lib is None else f'{lib:.4f}'} |")
    print(f"translated stream: online matches identical to the batch's: "
          f"{int(np.sum(q_on.index == q_b.index))} / {nq}")
    same = int(np.sum(m_on.index == m_b.index))
    print(f"online (centred) matches identical to the batch's: {same} / {nq}; trailing "
          f"matches equal to the centred ones: {int(np.sum(trailing.index == m_on.index))}, "
          f"more than 5 frames apart: "
          f"{int(np.sum(np.abs(trailing.index - m_on.index) > 5))}")
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("part", choices=["latency", "memory", "agreement", "deployment"])
    p.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 35768])
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--frames", type=int, default=None)
    p.add_argument("--size", type=int, default=1000)
    p.add_argument("--data", default=str(_default_data()))
    p.add_argument("--model", default="bench_online_model.spacp")
    a = p.parse_args()
    if a.part == "latency":
        run_latency(a.sizes, a.threads, a.frames or 200)
    elif a.part == "memory":
        run_memory(a.size, a.frames or 20000)
    elif a.part == "agreement":
        run_agreement(a.data)
    else:
        run_deployment(a.data, a.model)


if __name__ == "__main__":
    main()
