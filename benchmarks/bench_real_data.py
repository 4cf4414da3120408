"""SP-ACP on the real Nordland 64x32 frames: the gain of prediction, both ways, with controls,
over a grid of settings, several seeds and both halves of the frames.

The frames: 17-1799 of the public set (1,783 pairs, those of README's tables; get them with
`spacp fetch nordland`, into $SPACP_DATA or the cache folder). For every half (train on one
half of the frames, test on the other), superpixel count,
word count and seed, one predictor is fitted summer -> winter; for every translation mass it
predicts the test summer frames and SeqSLAM (ds=10) matches them both ways
(`spacp.experiments.compare_ways`): the predictions as the database against the real winter
queries, and as the queries against the real winter database, each beside both direct
baselines, the word images without translation and the best Gaussian blur of the raw
frames. SeqSLAM's contrast enhancement runs along the predicted sequence
(`seqslam_matchers(enhance="predicted")`: OpenSeqSLAM itself for a translated database).

    python benchmarks/bench_real_data.py [--data DIR] [--frames 17:1800|all]
        [--out results.jsonl] [--n-jobs 2]
        [--segments 64 128 256 400] [--words 256 1296 4096] [--masses 0.75 1.0]
        [--seeds 0 1 2] [--halves first second] [--plot sweep.png] [--vocabularies K]
        [--still-threshold T] [--neighbors 1 9] [--paintings translation aligned]

``--vocabularies K`` fits every setting with K members (``n_vocabularies``) whose
predictions are averaged; ``--neighbors K...`` scores every fit with each soft assignment
(``n_neighbors``; 1, the default, the tree's descent), predictions and word images;
``--paintings`` scores every fit with each painting (``painting``; the translation, the
default, or ``aligned``, which reads no mass: scored once, recorded under every mass);
``--still-threshold T`` leaves the still training pairs out (``still_threshold``);
``--words auto`` lets every vocabulary count its words from the descriptors it is given
(``HierarchicalVocabulary(n_words="auto")``). Results of different K, counts, paintings or
T are kept apart in --out.

Every finished fit is appended to --out (JSON lines), so an interrupted run resumes; the
table printed at the end gives, per setting and way, the mean and range over seeds and
halves of the gain over the better direct baseline and of what translation adds over the
word images and over the blur.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
from bench_seed_lottery import read_records
from joblib import Parallel, delayed

from spacp.cli import _n_words, _neighbors, _still_threshold  # spacp's own parsers
from spacp.predictor import PAINTINGS
from spacp.vocabulary import AUTO_MAX_WORDS

_HERE = Path(__file__).resolve().parent


def _default_data():
    """nordland_64x32 in the data home ($SPACP_DATA, else where spacp fetch puts it)."""
    from spacp.datasets import data_home

    try:
        return data_home() / "nordland_64x32"
    except FileNotFoundError:
        return Path("nordland_64x32")


def _load(data, frames):
    """The frames numbered ``frames`` (file NNNNN.png is frame NNNNN) of the folder, or all
    (None): frames 17-1799 of a fetched folder are the shared folder's, in the same order."""
    from spacp.datasets import load_aligned, load_nordland

    if frames is None:
        return load_aligned(data)
    data = Path(data)
    return load_nordland(data.name, data_home=data.parent, frames=frames, check="all")


def _halves(n):
    h = n // 2
    return {"first": (slice(h, n), slice(0, h)),  # test on the first half
            "second": (slice(0, h), slice(h, n))}  # test on the second half


def run_one(data, half, n_segments, n_words, masses, seed, frames=range(17, 1800),
            n_vocabularies=1, still_threshold=None, neighbors=(1,), paintings=("translation",)):
    """One fit, every soft assignment's count, painting and mass: the rows and the summary
    of compare_ways (the aligned painting reads no mass: scored once, its record repeated
    under every mass)."""
    from threadpoolctl import threadpool_limits

    import spacp
    from spacp.datasets import AlignedDataset, still_frames
    from spacp.experiments import compare_ways, seqslam_matchers, way_summary

    with threadpool_limits(1):
        ds = _load(data, frames)
        S, W = ds["summer"], ds["winter"]
        train, test = _halves(len(S))[half]
        t = time.perf_counter()
        acp = spacp.AppearanceChangePredictor(random_state=seed,
                                              n_vocabularies=n_vocabularies,
                                              still_threshold=still_threshold).set_params(
            segmenter__n_segments=n_segments, vocabulary__n_words=n_words)
        acp.fit(S[train], W[train])
        fit_seconds = time.perf_counter() - t
        queries, database = list(S[test]), list(W[test])
        still = still_frames(AlignedDataset({"summer": S[test], "winter": W[test]}))
        moving = np.flatnonzero(~still)
        out, scored, words = [], {}, {}
        for k, painting, mass in [(k, p, m) for k in neighbors for p in paintings
                                  for m in masses]:
            acp.set_params(dictionary__mass=mass, n_neighbors=k, painting=painting)
            if k not in words:  # the word images are drawn with the count too
                words[k] = acp.word_images(queries)
            if painting == "aligned" and (k, painting) in scored:
                out.append({**scored[(k, painting)], "mass": mass})
                continue
            predicted = acp.predict(queries)
            rows, _ = compare_ways(seqslam_matchers(10), queries, database, predicted,
                                   words[k], names=("summer", "winter"))
            rows_moving, _ = compare_ways(  # the still test frames left out
                seqslam_matchers(10), [queries[i] for i in moving],
                [database[i] for i in moving], [predicted[i] for i in moving],
                [words[k][i] for i in moving], names=("summer", "winter"))
            out.append({"half": half, "n_segments": n_segments, "n_words": n_words,
                        "mass": mass, "seed": seed, "n_words_": int(acp.vocabulary_source_.n_words_),
                        "n_words_made": [int(v.n_words_) for m in acp._members() for v in m[:2]],
                        "n_vocabularies": n_vocabularies, "still_threshold": still_threshold,
                        "n_neighbors": k, "painting": painting,
                        "n_still_pairs": len(acp.still_pairs_),
                        "fit_seconds": round(fit_seconds, 1), "summary": way_summary(rows),
                        "rows": rows, "n_still": int(still.sum()),
                        "summary_moving": way_summary(rows_moving), "rows_moving": rows_moving})
            scored[(k, painting)] = out[-1]
        return out


def _key(r):
    return (r["half"], r["n_segments"], r["n_words"], r["mass"], r["seed"],
            r.get("n_vocabularies", 1), r.get("still_threshold"), r.get("n_neighbors", 1),
            r.get("painting", "translation"))  # records before --paintings: the translation


def _words_order(words):
    """A sort key of a word count: numbers in order, then ``auto``."""
    return (1, 0) if words == "auto" else (0, words)


def summarise(records, key="summary"):
    """Mean and range over seeds and halves, per setting and way (``key``: "summary" for
    every test frame, "summary_moving" for the moving ones)."""
    groups = {}
    for r in records:
        for way, s in r[key].items():
            groups.setdefault((r["n_segments"], r["n_words"], r["mass"],
                               r.get("n_neighbors", 1), r.get("painting", "translation"), way),
                              []).append(
                (r["half"], r["seed"], s))
    halves = sorted({h for runs in groups.values() for h, _, _ in runs})
    lines = ["| superpixels | words | mass | neighbours | painting | way | max F mean (min-max) "
             "| vs best direct mean (min-max) | "
             + " | ".join(f"vs best direct, {h} half" for h in halves)
             + " | vs word images | vs blur | seed spread (max over halves) | runs |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(halves) + "---|---|---|---|"]
    for (seg, words, mass, k, painting, way), runs in sorted(groups.items(), key=lambda kv: (
            kv[0][0], _words_order(kv[0][1]), kv[0][2], kv[0][3], kv[0][4], kv[0][5])):
        f = np.array([s["max_f"] for _, _, s in runs])
        g = np.array([s["vs_best_direct"] for _, _, s in runs])
        w = np.array([s["vs_word_images"] for _, _, s in runs])
        b = np.array([s["vs_blur"] for _, _, s in runs])
        spread = max(np.ptp([s["max_f"] for h2, _, s in runs if h2 == h]) for h in
                     {h for h, _, _ in runs})
        per_half = " | ".join(
            f"{np.mean([s['vs_best_direct'] for h2, _, s in runs if h2 == h]):+.3f}"
            if any(h2 == h for h2, _, _ in runs) else "-" for h in halves)
        lines.append(f"| {seg} | {words} | {mass} | {k} | {painting} | {way} | {f.mean():.3f} ({f.min():.3f}-"
                     f"{f.max():.3f}) | {g.mean():+.3f} ({g.min():+.3f} to {g.max():+.3f}) | "
                     f"{per_half} | {w.mean():+.3f} | {b.mean():+.3f} | {spread:.3f} | "
                     f"{len(runs)} |")
    return "\n".join(lines)


def plot(records, path, key="summary"):
    """The sweep as a picture: the gain over the better direct baseline against the
    superpixel count, one line per word count, mass, soft assignment and painting (the
    aligned painting, which reads no mass, one line whatever the masses), both halves apart
    (mean over seeds, bars from the worst to the best seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    halves = sorted({r["half"] for r in records})
    ways = ("database", "queries")
    fig, axes = plt.subplots(len(halves), 2, figsize=(11, 3.6 * len(halves)), squeeze=False,
                             sharey=True)
    # the aligned records repeat one scoring under every mass: drawn once, massless
    seen, kept = set(), []
    for r in records:
        if r.get("painting") == "aligned":
            fit = (r["half"], r["n_segments"], r["n_words"], r["seed"], r.get("n_neighbors", 1))
            if fit in seen:
                continue
            seen.add(fit)
            r = {**r, "mass": None}
        kept.append(r)
    records = kept
    settings = sorted({(r["n_words"], r["mass"], r.get("n_neighbors", 1),
                        r.get("painting", "translation")) for r in records},
                      key=lambda wmkp: (_words_order(wmkp[0]),
                                        -1 if wmkp[1] is None else wmkp[1]) + wmkp[2:])
    for i, half in enumerate(halves):
        for j, way in enumerate(ways):
            ax = axes[i, j]
            for words, mass, k, painting in settings:
                by_seg = {}
                for r in records:
                    if (r["half"], r["n_words"], r["mass"], r.get("n_neighbors", 1),
                            r.get("painting", "translation")) == (
                            half, words, mass, k, painting) and way in r[key]:
                        by_seg.setdefault(r["n_segments"], []).append(
                            r[key][way]["vs_best_direct"])
                segs = sorted(by_seg)
                g = [np.array(by_seg[s]) for s in segs]
                mean = [v.mean() for v in g]
                lo = [v.mean() - v.min() for v in g]
                hi = [v.max() - v.mean() for v in g]
                ax.errorbar(segs, mean, yerr=[lo, hi], marker="o", capsize=3,
                            linestyle="-." if painting == "aligned" else "-" if mass == 1.0
                            else "--",
                            label=f"{words} words"
                            + (f", mass {mass:g}" if painting != "aligned" else "")
                            + (f", {k} neighbours" if k != 1 else "")
                            + (f", {painting}" if painting != "translation" else ""))
            ax.axhline(0, color="k", linewidth=0.8)
            ax.axhline(0.1, color="grey", linewidth=0.8, linestyle=":")
            ax.set_xscale("log", base=2)
            ax.set_xlabel("superpixels a 64x32 frame")
            ax.set_title(f"translated {way}, tested on the {half} half"
                         + (", moving frames" if key == "summary_moving" else ""))
            if j == 0:
                ax.set_ylabel("max F - better direct (SeqSLAM ds=10)")
    axes[0, 0].legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(_default_data()))
    p.add_argument("--frames", default="17:1800",
                   help="START:STOP, the frame numbers used (default: 17:1800, the 1,783 pairs "
                   "of README's tables), or 'all' (every frame of --data, in file-name order)")
    p.add_argument("--out", default="bench_real_data.jsonl")
    p.add_argument("--n-jobs", type=int, default=2)
    p.add_argument("--segments", type=int, nargs="+", default=[64, 128, 256, 400])
    p.add_argument("--words", type=_n_words, nargs="+", default=[256, 1296, 4096],
                   help="words a vocabulary, or auto (as many as its descriptors hold)")
    p.add_argument("--masses", type=float, nargs="+", default=[0.75, 1.0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--halves", nargs="+", default=["first", "second"])
    p.add_argument("--plot", default=None, help="write the sweep as a PNG (needs matplotlib)")
    p.add_argument("--vocabularies", type=int, default=1,
                   help="members whose predictions are averaged (n_vocabularies, default 1)")
    p.add_argument("--still-threshold", type=_still_threshold, default=None, metavar="T",
                   help="leave the still training pairs out (still_threshold, grey levels)")
    p.add_argument("--neighbors", type=_neighbors, nargs="+", default=[1], metavar="K",
                   help="soft assignments' n_neighbors (1: the descent's word), each scored "
                   "from the same fit")
    p.add_argument("--paintings", choices=PAINTINGS, nargs="+", default=["translation"],
                   help="paintings (painting), each scored from the same fit")
    a = p.parse_args(argv)
    a.neighbors = list(dict.fromkeys(a.neighbors))
    a.paintings = list(dict.fromkeys(a.paintings))
    if not Path(a.data).is_dir():
        raise SystemExit(f"no data at {a.data}: get the frames with `spacp fetch nordland`, "
                         "or pass --data, or set SPACP_DATA")
    if a.frames == "all":
        frames = None
    else:
        start, stop = a.frames.split(":")
        frames = range(int(start), int(stop))
    out = Path(a.out)
    done = {}
    if out.is_file():  # a last line cut short by a killed run is dropped and measured again
        for r in read_records(out):
            if "summary_moving" in r:  # records of older runs are measured again
                done[_key(r)] = r
    todo = [(h, s, w, seed) for h in a.halves for s in a.segments for w in a.words
            for seed in a.seeds
            if any((h, s, w, m, seed, a.vocabularies, a.still_threshold, k, pt) not in done
                   for m in a.masses for k in a.neighbors for pt in a.paintings)]
    # the largest fits first, so that the two workers finish together
    todo.sort(key=lambda t: -t[1] * np.log(t[2] if t[2] != "auto" else AUTO_MAX_WORDS))
    print(f"{len(todo)} fits to run ({len(done)} results already in {out})", flush=True)
    jobs = Parallel(n_jobs=a.n_jobs, return_as="generator_unordered")(
        delayed(run_one)(a.data, h, s, w, a.masses, seed, frames, a.vocabularies,
                         a.still_threshold, a.neighbors, a.paintings)
        for h, s, w, seed in todo)
    with open(out, "a") as fh:
        for results in jobs:
            for r in results:
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                done[_key(r)] = r
                print(f"{r['half']:6s} {r['n_segments']:4d} {r['n_words']!s:>5} {r['mass']:.2f} "
                      f"k {r['n_neighbors']} {r.get('painting', 'translation')} seed {r['seed']}: "
                      + ", ".join(
                          f"{way} {s['max_f']:.3f} ({s['vs_best_direct']:+.3f})"
                          for way, s in r["summary"].items()) + "; moving frames: " + ", ".join(
                          f"{way} {s['max_f']:.3f} ({s['vs_best_direct']:+.3f})"
                          for way, s in r["summary_moving"].items()), flush=True)
    wanted = [r for k, r in done.items() if k[0] in a.halves and k[1] in a.segments
              and k[2] in a.words and k[3] in a.masses and k[4] in a.seeds
              and k[5] == a.vocabularies and k[6] == a.still_threshold
              and k[7] in a.neighbors and k[8] in a.paintings]
    print("every test frame:")
    print(summarise(wanted))
    print("\nthe moving test frames (still ones left out, spacp.datasets.still_frames):")
    print(summarise(wanted, "summary_moving"))
    if a.plot:
        plot(wanted, a.plot)
        moving = Path(a.plot).with_name(Path(a.plot).stem + "_moving.png")
        plot(wanted, moving, "summary_moving")
        print(f"wrote {a.plot} and {moving}")


if __name__ == "__main__":
    main()
