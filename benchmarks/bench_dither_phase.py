"""Whether the dither's one phase for every frame is what spreads the seeds (issue 23):
the same fitted models' predictions quantised to uint8 three ways, scored by SeqSLAM
ds = 10 on the real Nordland 64x32 frames.

spacp dithers every prediction with one 8 x 8 Bayer matrix tiled from the top left, so
that a prediction of an image does not depend on the sequence the image is in; every
predicted frame of a sequence then carries the same pattern where it is flat. If that
correlation across frames (which SeqSLAM's ds = 10 trajectory sums would not average out)
were what makes a model's score its seed's, a pattern that changes from frame to frame
would narrow the seeds. For every fold and seed, ``default_predictor`` is fitted as
``bench_seed_lottery.py`` fits it (``--pairs N``: the N training pairs just before the
fold), predicts the fold's summer frames as float (``predict`` of float frames: no
quantisation), and the floats are quantised

- ``fixed``: spacp's dither (``floor(255 v + t)``, ``t`` the Bayer thresholds tiled from
  the top left; checked equal to ``predict``'s uint8 output, pixel for pixel);
- ``frame``: the same thresholds shifted by ``(i mod 8, 3 i mod 8)`` on the ``i``-th test
  frame (every 8 x 8 block still takes every threshold once: its mean and two levels
  kept);
- ``tpdf``: triangular noise two levels wide, ``t = u1 + u2 - 1/2`` with ``u1, u2``
  uniform, independent pixel by pixel and frame by frame (seeded by the frame's index).

    python benchmarks/bench_dither_phase.py [--data DIR] [--folds 2] [--pairs 600]
        [--seeds 0 1 2 3 4] [--out dither_phase.jsonl]

Every finished (fold, pairs, seed) is appended to ``--out`` (JSON lines), so an
interrupted run resumes; the table at the end gives, per fold, training size and
quantisation, every seed's translated database (every frame), the spread over the seeds,
the mean, the largest gap to the translated queries and the moving frames' spread. One
fit of 600 pairs takes about 80 s on two cores with other work beside it. What it found:
docs/experiments.md, "The dither's phase frame by frame, and dither noise".
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from bench_seed_lottery import _default_data, load_fold, score_ways, training_pairs

WAYS = ("fixed", "frame", "tpdf")


def _tile(t, shape):
    return np.tile(t, (-(-shape[0] // 8), -(-shape[1] // 8)))[:shape[0], :shape[1]]


def quantise(image, thresholds):
    """``clip(floor(255 v + t), 0, 255)`` as uint8 (``t`` (H, W), broadcast over channels)."""
    t = thresholds[:, :, None] if image.ndim == 3 else thresholds
    return np.clip(np.floor(image * np.float32(255) + t), 0, 255).astype(np.uint8)


def thresholds(way, i, shape):
    """The thresholds of the ``i``-th frame of ``shape`` for one way of quantising."""
    from spacp._pixels import BAYER_THRESHOLDS, dither_thresholds

    if way == "fixed":
        return dither_thresholds(*shape[:2])
    if way == "frame":
        return _tile(np.roll(BAYER_THRESHOLDS, (i % 8, (3 * i) % 8), axis=(0, 1)), shape)
    u = [np.random.default_rng(i + k * 10**6).random(shape[:2], dtype=np.float32) for k in (0, 1)]
    return u[0] + u[1] - np.float32(0.5)


def run_one(data, fold, pairs, seed):
    from spacp.experiments import default_predictor, seqslam_matchers

    S, W, train, test, moving = load_fold(data, fold)
    train = training_pairs(train, test, pairs)
    queries, database = [S[i] for i in test], [W[i] for i in test]
    t0 = time.perf_counter()
    acp = default_predictor(S[0].shape, len(train), random_state=seed, n_jobs=1)
    acp.fit([S[i] for i in train], [W[i] for i in train])
    fit_seconds = round(time.perf_counter() - t0, 1)
    scale = np.float32(1.0 / 255)  # as spacp reads uint8 frames
    floats = acp.predict([q.astype(np.float32) * scale for q in queries])
    own = acp.predict(queries)
    m = seqslam_matchers(10)
    record = {"fold": fold, "pairs": len(train), "seed": seed, "fit_seconds": fit_seconds}
    for way in WAYS:
        predicted = [quantise(f, thresholds(way, i, f.shape)) for i, f in enumerate(floats)]
        if way == "fixed" and not all((a == b).all() for a, b in zip(predicted, own)):
            raise AssertionError("the fixed phase does not reproduce predict's uint8 output")
        record[way] = score_ways(m, predicted, database, moving)
    return record


def table(records):
    lines = ["| fold x pairs | quantisation | every frame (seeds in order) | spread | mean "
             "| largest queries gap | moving: spread |", "|---|---|---|---|---|---|---|"]
    groups = {}
    for r in sorted(records, key=lambda r: (r["fold"], r["pairs"], r["seed"])):
        groups.setdefault((r["fold"], r["pairs"]), {})[r["seed"]] = r  # a seed once
    for (fold, pairs), by_seed in groups.items():
        rs = list(by_seed.values())
        for way in WAYS:
            d = [r[way]["all"]["database"] for r in rs]
            q = [r[way]["all"]["queries"] for r in rs]
            mv = [r[way]["moving"]["database"] for r in rs]
            lines.append(f"| {fold} x {pairs} | {way} | {' '.join(f'{x:.3f}' for x in d)} "
                         f"| {max(d) - min(d):.3f} | {np.mean(d):.3f} "
                         f"| {max(abs(a - b) for a, b in zip(d, q)):.3f} "
                         f"| {max(mv) - min(mv):.3f} |")
    return "\n".join(lines)


def main(argv=None):
    from bench_seed_lottery import folds, read_records

    p = argparse.ArgumentParser(description=__doc__.partition("\n")[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--folds", type=int, nargs="+", default=[2], choices=range(6))
    p.add_argument("--pairs", type=int, nargs="+", default=[600])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--out", type=Path, default=Path("dither_phase.jsonl"))
    a = p.parse_args(argv)
    data = a.data or _default_data()
    if not data.is_dir():
        p.error(f"{data} not found: get the frames with `spacp fetch nordland` or pass "
                "--data DIR")
    if a.out.is_dir() or not a.out.parent.is_dir():
        p.error(f"--out {a.out}: not a file in an existing folder")
    a.folds, a.pairs, a.seeds = (list(dict.fromkeys(x)) for x in (a.folds, a.pairs, a.seeds))
    from spacp.datasets import load_aligned

    sizes = [len(train) for train, _ in folds(len(load_aligned(data)["summer"]))]
    for fold in a.folds:  # every size checked before the first fit
        bad = [n for n in a.pairs if not 2 <= n <= sizes[fold]]
        if bad:
            p.error(f"--pairs must be between 2 and {sizes[fold]} (fold {fold}'s training "
                    f"pairs), got {bad}")
    done = {}
    if a.out.exists():
        try:
            records = read_records(a.out)
            done = {(r["fold"], r["pairs"], r["seed"]): r for r in records}
        except (ValueError, TypeError, KeyError) as exc:
            p.error(f"--out {a.out} holds no records of this benchmark ({exc}); mend it "
                    "or choose another file")
    for fold in a.folds:
        for pairs in a.pairs:
            for seed in a.seeds:
                if (fold, pairs, seed) in done:  # resumed
                    continue
                record = run_one(data, fold, pairs, seed)
                done[fold, pairs, seed] = record
                with open(a.out, "a") as fh:  # one whole line a record, flushed
                    fh.write(json.dumps(record) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
                print(json.dumps(record), flush=True)
    print(table([r for (f, n, x), r in done.items()
                 if f in a.folds and n in a.pairs and x in a.seeds]))


if __name__ == "__main__":
    main()
