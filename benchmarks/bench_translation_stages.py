"""Which stage of a prediction draws the seed lottery at coarse settings (issue 23):
the paper's translation, the same models' predictions with the target vocabulary taken out,
and their word images, seed by seed, on one fold of the real Nordland 64x32 frames.

For every seed and setting (superpixels x words), ``default_predictor`` with one member
(``n_vocabularies=1``, the model the aligned control is made from) is fitted summer ->
winter on the five sixths of the 1,783 shared pairs outside the fold (route order, as
``bench_seed_lottery.py`` cuts them) and its predictions of the fold's summer frames are
matched by SeqSLAM ds = 10 against the real winter frames (translated database), four ways:

- ``mass 0.75`` and ``mass 1.0``: SP-ACP as the paper defines it, the kept target words'
  patches mixed with weights P(b | a);
- ``aligned``: the control without a target vocabulary: every source word painted with the
  mean of the *winter* training frames over its own training superpixels (their bounding
  boxes resized to P x P, masked, as a word patch is made), i.e. the mass-1.0 translation
  in the limit of one target word a pixel. Not a spacp option: a measurement of how much of
  the spread the target vocabulary brings;
- ``word images``: the source frames drawn in their own (summer) words, no translation.

    python benchmarks/bench_translation_stages.py [--data DIR] [--fold 5]
        [--settings 256x256 128x256 400x256] [--seeds 0 1 2 3 4] [--out stages.jsonl]

Every finished (setting, seed) is appended to ``--out`` (JSON lines), so an interrupted run
resumes; the table at the end gives every way's max F per seed and the spread (max - min).
A seed of 256 x 256 takes about a minute on two cores.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_seed_lottery import _default_data, load_fold, read_records

WAYS = ("mass 0.75", "mass 1.0", "aligned", "word images")


def _aligned_sums(acp, memory, pairs):
    """Per pair: the winter frame's masked patch sums over the summer frame's superpixels,
    by summer word."""
    from spacp._image_features import _features
    from spacp.types import Segmentation
    from spacp.vocabulary import image_patch_sums

    out = []
    for source, target in pairs:
        f = _features(acp.segmenter_, acp.descriptor_, memory, source)
        words = acp.vocabulary_source_.predict(f)
        seg = Segmentation.from_labels(target, f.segmentation.labels)
        out.append(image_patch_sums(seg, words, acp.vocabulary_source_.patch_size))
    return out


def aligned_table(acp, sources, targets, n_jobs=2):
    """The mean target appearance of every source word over its training superpixels
    (unseen words: the dictionary's fallback word's)."""
    from joblib import Memory, Parallel, delayed

    from spacp.vocabulary import _PatchSums

    voc = acp.vocabulary_source_
    sums = _PatchSums(voc.n_words_, voc.patch_size)
    memory = Memory(None, verbose=0)
    chunks = [list(zip(sources[c:c + 100], targets[c:c + 100]))
              for c in range(0, len(sources), 100)]
    for part in Parallel(n_jobs=n_jobs)(delayed(_aligned_sums)(acp, memory, ch) for ch in chunks):
        for image_sums in part:
            sums.add(*image_sums)
    table = sums.patches()
    seen = sums.weight.sum(axis=1) > 0
    fallback = acp.dictionary_.source_fallback_
    rows = np.where(seen, np.arange(voc.n_words_), np.maximum(fallback, 0))
    return table[rows]


def paint_with(acp, images, table):
    """The images painted from ``table[source word]``, dithered as predict does."""
    from joblib import Memory

    from spacp._image_features import _features
    from spacp._pixels import from_float
    from spacp.synthesis import paint

    memory = Memory(None, verbose=0)
    out = []
    for image in images:
        f = _features(acp.segmenter_, acp.descriptor_, memory, image)
        out.append(from_float(paint(f.segmentation, table, acp.vocabulary_source_.predict(f)),
                              like=image, dither=True))
    return out


def run_one(data, fold, n_segments, n_words, seed, n_jobs):
    from spacp.experiments import default_predictor, seqslam_matchers
    from spacp.metrics import aligned_evaluation

    S, W, train, test, moving = load_fold(data, fold)
    queries, database = [S[i] for i in test], [W[i] for i in test]
    t = time.perf_counter()
    # one member: the grid's models, and the one vocabulary pair the aligned control paints
    # from (its table and paint_with use the first member's words only)
    acp = default_predictor(S[0].shape, len(train), random_state=seed, n_jobs=n_jobs,
                            n_vocabularies=1)
    acp.set_params(segmenter__n_segments=n_segments, vocabulary__n_words=n_words)
    acp.fit([S[i] for i in train], [W[i] for i in train])
    fit_seconds = time.perf_counter() - t
    predicted = {}
    for mass in (0.75, 1.0):
        predicted[f"mass {mass}"] = acp.set_params(dictionary__mass=mass).predict(queries)
    t = time.perf_counter()
    table = aligned_table(acp, [S[i] for i in train], [W[i] for i in train], n_jobs)
    aligned_seconds = time.perf_counter() - t
    predicted["aligned"] = paint_with(acp, queries, table)
    predicted["word images"] = acp.word_images(queries)
    matcher = seqslam_matchers(10)["database"]
    record = {"fold": fold, "n_segments": n_segments, "n_words": n_words, "seed": seed,
              "fit_seconds": round(fit_seconds, 1), "aligned_seconds": round(aligned_seconds, 1)}
    for frames, idx in (("all", np.arange(len(test))), ("moving", moving)):
        pick = lambda seq: [seq[i] for i in idx]
        record[frames] = {way: round(aligned_evaluation(matcher, pick(images), pick(database),
                                                        5)[0].max_f_score(), 3)
                          for way, images in predicted.items()}
    return record


def table(records):
    lines = ["| superpixels | words | frames | " + " | ".join(f"{w} (seeds) | spread" for w in WAYS)
             + " |", "|---|---|---|" + "---|---|" * len(WAYS)]
    for key in sorted({(r["n_segments"], r["n_words"]) for r in records}):
        rs = sorted((r for r in records if (r["n_segments"], r["n_words"]) == key),
                    key=lambda r: r["seed"])
        for frames in ("all", "moving"):
            cells = []
            for way in WAYS:
                v = [r[frames][way] for r in rs]
                cells.append(f"{' '.join(f'{x:.3f}' for x in v)} | {max(v) - min(v):.3f}")
            lines.append(f"| {key[0]} | {key[1]} | {frames} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--fold", type=int, default=5)
    p.add_argument("--settings", nargs="+", default=["256x256", "128x256", "400x256"],
                   help="SUPERPIXELSxWORDS")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--out", type=Path, default=Path("stages.jsonl"))
    p.add_argument("--n-jobs", type=int, default=2)
    a = p.parse_args(argv)
    data = a.data or _default_data()
    if not Path(data).is_dir():
        p.error(f"no frames in {data}: run `spacp fetch nordland` first, or give --data")
    try:
        settings = [tuple(int(v) for v in s.lower().split("x")) for s in a.settings]
    except ValueError:
        p.error(f"--settings takes SUPERPIXELSxWORDS, e.g. 256x256, got {a.settings}")
    done = {}
    if a.out.exists():
        for r in read_records(a.out):  # a last line cut short is measured again
            done[(r["fold"], r["n_segments"], r["n_words"], r["seed"])] = r
    for n_segments, n_words in settings:
        for seed in a.seeds:
            key = (a.fold, n_segments, n_words, seed)
            if key in done:
                continue
            r = run_one(data, a.fold, n_segments, n_words, seed, a.n_jobs)
            done[key] = r
            with open(a.out, "a") as fh:
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            print(json.dumps(r), flush=True)
    print(table([r for k, r in done.items() if k[0] == a.fold and k[3] in a.seeds
                 and (k[1], k[2]) in settings]))


if __name__ == "__main__":
    main()
