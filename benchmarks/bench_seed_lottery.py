"""The seed lottery (issue 23): SP-ACP's gain over direct matching, fold by fold and seed by
seed, with the predictions rounded to uint8 (``dither=False``, spacp 0.1) and dithered
(``dither=True``, the default since 0.2), on the real Nordland 64x32 frames.

The frames (``spacp fetch nordland``, frames 17-1799, or ``--data DIR``) are cut into six
folds in route order; for every fold and seed, ``default_predictor`` is fitted summer ->
winter on the other five sixths (1,486 pairs) and predicts the fold's summer frames, once
rounded and once dithered (the same fitted model: dithering only changes how the float
prediction becomes uint8). SeqSLAM ds = 10 matches them both ways through
`spacp.experiments.compare_ways` (enhancement along the predicted sequence), beside the
better direct baseline and the word images without translation, on every test frame and
on the moving ones (`spacp.datasets.still_frames`). It also counts the flat 8 x 8 blocks of
the predictions' SeqSLAM thumbnails: blocks that OpenSeqSLAM's patch normalisation maps to
0 while a real frame's block maps to about 127 (docs/experiments.md, "The seed lottery").

    python benchmarks/bench_seed_lottery.py [--data DIR] [--folds 0 1 2 3 4 5]
        [--seeds 0 1 2 3 4] [--out lottery.jsonl] [--n-jobs 2] [--figure FOLD SEED SEED PATH]
        [--segments N] [--words N] [--mass M [M ...]] [--vocabularies K] [--pairs N]
        [--painting translation aligned calibrated] [--source-share S [S ...]]
        [--still-threshold T [--still-out-of vocabularies]] [--phases DY,DX [DY,DX ...]]
        [--neighbors K [K ...]] [--beside]

``default_predictor`` takes three members at these frames (docs/experiments.md's fold
tables before "The default takes three members" are one member's: ``--vocabularies 1``); the records name the
members they measured, and a record of the one-member default written before the default
took three is not taken for the default's now.

``--segments``, ``--words`` and ``--mass`` replace the default predictor's superpixels,
words and translation mass (a grid setting; several masses are scored from one fit, the
mass being a prediction-time parameter), ``--vocabularies`` its ``n_vocabularies``
(members whose predictions are averaged), ``--pairs`` trains on the N pairs just
before the fold in route order (the pairs after it once those run out) instead of all
five sixths (a training size), ``--painting`` the predictor's paintings (``translation``,
the paper's and the default, ``aligned`` and ``calibrated``; like the masses, every painting is scored
from the one fit, as the painting is read at prediction time), ``--source-share`` the
shares of the source word's own patch mixed into the painting (``source_share``, 0 the
default; read at prediction time too, every share scored with every painting and mass
from the one fit), ``--phases`` also scores every model's dithered predictions with the
dither's 8 x 8 Bayer matrix shifted by each ``DY,DX`` (every pixel moves by less than two
levels, every block keeps its mean: the spread over the phases is what max F moves without
the model changing, and a second table gives it seed by seed, beside the spread of the
seeds' means over the phases), ``--neighbors`` the soft assignments' word counts
(``n_neighbors``, 1 the tree's descent, its one word; default the default predictor's, 9
below 854x480, whose records are keyed by the count, apart from those the descent made
when it was the default; read at prediction time too, every count scored with every
painting, share and mass from the one fit), ``--beside`` also matches every model's
dithered predictions *beside* the real frames (:func:`score_beside`: the summer frame and
its prediction side by side against the winter frame beside itself, one SeqSLAM over both
halves; docs/experiments.md, "Matching the prediction beside the real frame", and a third
table gives it seed by seed). Every finished (fold, seed, setting) is appended
to ``--out`` (JSON lines), so an interrupted run resumes; the table printed at the end
gives, per fold and setting, every seed's max F and the spread over seeds (max - min) with
and without dithering. A fit of 1,486 pairs takes about a minute on two idle cores (one
member).
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from spacp.cli import _n_words  # --words: spacp's own --n-words

N_FOLDS = 6


def _default_data():
    from spacp.datasets import data_home

    try:
        return Path(data_home()) / "nordland_64x32"
    except FileNotFoundError:  # no data home yet: main() says how to get the frames
        return Path("nordland_64x32")


def folds(n):
    """(train indices, test indices) of the six folds in route order."""
    bounds = np.linspace(0, n, N_FOLDS + 1).round().astype(int)
    for k in range(N_FOLDS):
        test = np.arange(bounds[k], bounds[k + 1])
        yield np.setdiff1d(np.arange(n), test), test


def load_fold(data, fold):
    """The frames and the fold's split: ``(S, W, train, test, moving)``, ``moving`` the
    indices into ``test`` of the frames where the camera moves."""
    from spacp.datasets import AlignedDataset, load_aligned, still_frames

    ds = load_aligned(data)
    S, W = ds["summer"], ds["winter"]
    train, test = list(folds(len(S)))[fold]
    still = still_frames(AlignedDataset({"summer": S[test[0]:test[-1] + 1],
                                         "winter": W[test[0]:test[-1] + 1]}))
    return S, W, train, test, np.flatnonzero(~still)


def training_pairs(train, test, n):
    """The ``n`` training indices just before the fold in route order (then the ones just
    after it, when fewer than ``n`` come before)."""
    if not 2 <= n <= len(train):
        raise ValueError(f"--pairs must be between 2 and {len(train)}, got {n}")
    before, after = train[train < test[0]], train[train > test[-1]]
    ordered = np.concatenate([before[::-1], after])[:n]
    return np.sort(ordered)


def flat_blocks(images, patch=8):
    """The share of patch x patch blocks of the images' SeqSLAM thumbnails that are flat."""
    from spacp.place_recognition._preprocess import thumbnail

    g = np.stack([thumbnail(x, (32, 64)) for x in images]).astype(np.int16)
    h, w = g.shape[1] // patch * patch, g.shape[2] // patch * patch
    b = g[:, :h, :w].reshape(len(g), h // patch, patch, w // patch, patch)
    return float((b.max(axis=(2, 4)) == b.min(axis=(2, 4))).mean())


def _setting(a):
    """The setting's overrides of the default predictor (None: the default's)."""
    setting = {"segments": a.segments, "words": a.words, "mass": a.mass,
               "vocabularies": a.vocabularies, "pairs": a.pairs}
    if a.still_threshold is not None:  # records written before the option keep their keys
        setting["still_threshold"] = a.still_threshold
    if a.still_out_of != "fit":  # and so do those of the still pairs out of the whole fit
        setting["still_out_of"] = a.still_out_of
    if getattr(a, "beside", False):  # and those that did not match beside the frames
        setting["beside"] = True
    if getattr(a, "phases", None):  # and those measured at spacp's phase only
        # every phase is scored from the one model: in order, each once (one measurement
        # whatever order --phases gives them in, one resume key)
        setting["phases"] = [list(x) for x in sorted(set(a.phases))]
    return setting


def _painting(name):
    """A setting's painting: None for the default's translation (so the records written
    before the option keep their keys), the name otherwise."""
    return None if name in (None, "translation") else name


def _share(value):
    """A setting's source share: None for the default's 0 (so the records written before
    the option keep their keys), the share otherwise."""
    return None if value in (None, 0) else float(value)


def _neighbors(value):
    """A setting's soft assignment: None for the default's one word (so the records written
    before the option keep their keys), the count otherwise."""
    return None if value in (None, 1) else int(value)


def _key(r):
    s = r.get("setting", {})
    members = s.get("vocabularies")
    if members is None:  # the default's then: what the record measured (one member before
        members = r.get("n_vocabularies", 1)  # default_predictor took three)
    key = (r["fold"], r["seed"], s.get("segments"), s.get("words"), s.get("mass"),
           members, s.get("pairs"), _painting(s.get("painting")), _share(s.get("source_share")),
           _still(s))
    if _neighbors(s.get("n_neighbors")) is not None:  # the hard words' records keep theirs
        key += (("n_neighbors", _neighbors(s["n_neighbors"])),)
    if s.get("beside"):  # the records that did not match beside the frames keep theirs
        key += ("beside",)
    # the phases last, where a setting has them: the records without keep their keys
    phases = s.get("phases")
    return key + (tuple(tuple(x) for x in phases),) if phases else key


def _still(setting):
    """A setting's still pairs: the threshold ("default": the default's), with what they
    are left out of where it is not the whole fit (a setting naming "fit", the default, is
    the setting without it)."""
    threshold = setting.get("still_threshold", "default")
    out_of = setting.get("still_out_of")
    return threshold if out_of in (None, "fit") else (threshold, out_of)


def default_members(data):
    """The members ``default_predictor`` takes for the frames of ``data``."""
    from spacp.datasets import load_aligned
    from spacp.experiments import default_predictor

    return default_predictor(load_aligned(data).image_shape, 2).n_vocabularies


def default_neighbors(data):
    """The soft assignment's count ``default_predictor`` takes for the frames of ``data``
    (1: the descent)."""
    from spacp.datasets import load_aligned
    from spacp.experiments import default_predictor

    return default_predictor(load_aligned(data).image_shape, 2).n_neighbors


def read_records(path):
    """The records of ``path`` (JSON lines). A last line cut short (a run killed while
    writing it) is dropped and the file rewritten without it (atomically), so that the
    next record is not appended onto it; a bad line before the last is an error naming it."""
    text = path.read_text()
    lines = text.splitlines()
    records = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if i < len(lines) - 1:
                raise ValueError(f"{path}, line {i + 1}: not a JSON record; mend or remove "
                                 "it") from None
            print(f"{path}: its last line is cut short (an interrupted run); measuring it "
                  "again", flush=True)
            lines = lines[:i]
    if text and (len(lines) < len(text.splitlines()) or not text.endswith("\n")):
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w") as fh:
            fh.write("".join(line + "\n" for line in lines))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    return records


def _phase(text):
    """``--phases``: one shift ``DY,DX`` of the dither's Bayer matrix (each in 0..7)."""
    try:
        dy, dx = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a phase is DY,DX (two integers), got {text!r}") from None
    if not (0 <= dy < 8 and 0 <= dx < 8):
        raise argparse.ArgumentTypeError(f"a phase's DY and DX are in 0..7, got {text!r}")
    return dy, dx


def score_ways(matchers, predicted, database, moving):
    """The translated database and queries' max F of ``predicted`` against ``database``
    (``matchers``: :func:`spacp.experiments.seqslam_matchers`), on every frame and on the
    ``moving`` ones, arranged as ``compare_ways`` arranges them."""
    from spacp.metrics import aligned_evaluation

    scores = {}
    for name, idx in (("all", np.arange(len(predicted))), ("moving", moving)):
        p, w = [predicted[i] for i in idx], [database[i] for i in idx]
        scores[name] = {
            "database": round(aligned_evaluation(matchers["database"], p, w)[0].max_f_score(), 3),
            "queries": round(aligned_evaluation(matchers["queries"], w, p)[0].max_f_score(), 3)}
    return scores


def score_beside(summer, predicted, winter, moving, ds=10):
    """The prediction matched *beside* the real frame: every summer frame and its
    prediction side by side (one image twice as wide) against every winter frame beside
    itself, by one SeqSLAM whose thumbnail is twice as wide as the default's
    (``image_size=(32, 128)``), so every difference is the sum of the two halves' and no
    8 x 8 block straddles them; OpenSeqSLAM's enhancement along the database, as the
    translated database's. Beside it the same two arrangements of the real frames alone
    (``direct``: the summer frames as the database, OpenSeqSLAM's enhancement) and of the
    prediction alone (``translated``: the translated database), on every frame and on the
    ``moving`` ones; max F, ds = ``ds``."""
    from spacp.metrics import aligned_evaluation
    from spacp.place_recognition import SeqSLAM

    wide = SeqSLAM(ds=ds, image_size=(32, 128))
    one = SeqSLAM(ds=ds)
    out = {}
    for name, idx in (("all", np.arange(len(predicted))), ("moving", moving)):
        s, p, w = ([seq[i] for i in idx] for seq in (summer, predicted, winter))
        pairs = [np.hstack([a, b]) for a, b in zip(s, p)]
        twice = [np.hstack([a, a]) for a in w]

        def max_f(matcher, database, queries):
            return round(aligned_evaluation(matcher, database, queries)[0].max_f_score(), 3)

        out[name] = {"direct": max_f(one, s, w), "translated": max_f(one, p, w),
                     "beside": max_f(wide, pairs, twice)}
    return out


def score_phases(acp, queries, database, moving, phases):
    """The translated database and queries' max F (every frame, moving ones) with the
    dither's 8 x 8 Bayer matrix shifted by each ``(dy, dx)`` of ``phases``: a change of
    every pixel by less than two levels that keeps every block's mean, so the spread over
    the phases is what max F moves without the model changing (the measurement's
    resolution). Predicted in this process (``n_jobs=1``), the thresholds patched for the
    call and restored."""
    import spacp._pixels as pixels
    from spacp.experiments import seqslam_matchers

    m = seqslam_matchers(10)
    own, n_jobs = pixels.BAYER_THRESHOLDS, acp.n_jobs
    out = {}
    try:
        acp.set_params(dither=True, n_jobs=1)
        for dy, dx in phases:
            pixels.BAYER_THRESHOLDS = np.ascontiguousarray(np.roll(own, (dy, dx), axis=(0, 1)))
            out[f"{dy},{dx}"] = score_ways(m, acp.predict(queries), database, moving)
    finally:
        pixels.BAYER_THRESHOLDS = own
        acp.set_params(n_jobs=n_jobs)
    return out


def run_one(data, fold, seed, n_jobs, setting=None, rounded=True, masses=None,
            paintings=None, shares=None, phases=None, neighbors=None, beside=False):
    """The records of one fit: one a translation mass, painting and source share
    (``masses``, default the setting's or the default predictor's; ``paintings``, default
    the translation; ``shares``, default 0; every combination); all are prediction-time
    parameters, so one fit serves them all (and ``neighbors``, soft assignments'
    ``n_neighbors``, default 1). ``masses`` may instead hold ``(mass, painting)`` pairs,
    ``(mass, painting, share)`` triples or ``(mass, painting, share, neighbors)``
    quadruples, the combinations to score.
    ``phases`` (``(dy, dx)`` shifts of the dither) adds each combination's scores at those
    phases (:func:`score_phases`) under ``"phases"``; ``beside`` adds the dithered
    predictions matched beside the real frames (:func:`score_beside`) under ``"beside"``."""
    from spacp.experiments import compare_ways, default_predictor, seqslam_matchers

    S, W, train, test, moving = load_fold(data, fold)
    setting = setting or {}
    # every record's soft assignment is its combination's own, not the setting's (main
    # passes the first setting, which holds the first combination's count)
    base = {name: v for name, v in setting.items() if name != "n_neighbors"}
    if setting.get("pairs") is not None:
        train = training_pairs(train, test, setting["pairs"])
    queries, database = [S[i] for i in test], [W[i] for i in test]
    t = time.perf_counter()
    acp = default_predictor(S[0].shape, len(train), random_state=seed, n_jobs=n_jobs)
    for name, param in (("segments", "segmenter__n_segments"), ("words", "vocabulary__n_words"),
                        ("mass", "dictionary__mass"), ("vocabularies", "n_vocabularies"),
                        ("still_threshold", "still_threshold"), ("still_out_of", "still_out_of")):
        if setting.get(name) is not None:
            acp.set_params(**{param: setting[name]})
    acp.fit([S[i] for i in train], [W[i] for i in train])
    fit_seconds = round(time.perf_counter() - t, 1)
    records = []
    combos = [(m + (x, k)[len(m) - 2:] if len(m) < 4 else m) if isinstance(m, tuple)
              else (m, p, x, k)
              for m in masses or [setting.get("mass")] for p in paintings or [None]
              for x in shares or [None] for k in neighbors or [None]]
    combos = list(dict.fromkeys((m, _painting(p), _share(x), _neighbors(k))
                                for m, p, x, k in combos))
    scored = {}
    for mass, painting, share, k in combos:  # a combination given twice is scored once
        if mass is not None:
            acp.set_params(dictionary__mass=mass)
        acp.set_params(painting=painting or "translation", source_share=share or 0.0,
                       n_neighbors=k or 1)
        params = acp.get_params()
        record = {"fold": fold, "seed": seed, "n_train": len(train), "n_test": len(test),
                  "n_moving": len(moving), "fit_seconds": fit_seconds,
                  "setting": {**base, "mass": mass, "painting": painting,
                              "source_share": share,
                              **({"n_neighbors": k} if k is not None else {})},
                  "painting": params["painting"], "source_share": params["source_share"],
                  "n_segments": params["segmenter__n_segments"],
                  "n_words": params["vocabulary__n_words"], "mass": params["dictionary__mass"],
                  "n_words_made": [int(v.n_words_) for m in acp._members() for v in m[:2]],
                  "n_vocabularies": params["n_vocabularies"],
                  "n_neighbors": params["n_neighbors"],
                  "still_threshold": params["still_threshold"],
                  "still_out_of": params["still_out_of"],
                  "n_still_pairs": len(acp.still_pairs_)}
        if painting == "aligned" and scored.get(("aligned", share, k)):  # the aligned
            record.update(scored[("aligned", share, k)])  # painting reads no mass: scored once
            records.append(record)
            continue
        for dither in ((False, True) if rounded else (True,)):
            acp.set_params(dither=dither)
            predicted, words = acp.predict(queries), acp.word_images(queries)
            out = {"flat_blocks": round(flat_blocks(predicted), 5)}
            for name, idx in (("all", np.arange(len(test))), ("moving", moving)):
                pick = lambda seq: [seq[i] for i in idx]
                rows, _ = compare_ways(seqslam_matchers(10), pick(queries), pick(database),
                                       pick(predicted), pick(words), names=("summer", "winter"))

                def best(inp, way):
                    return round(max(r["max_f"] for r in rows
                                     if r["input"] == inp and r["translate"] == way), 3)

                out[name] = {"direct": round(max(r["max_f"] for r in rows
                                                 if r["input"] == "real"), 3),
                             "database": best("predicted", "database"),
                             "queries": best("predicted", "queries"),
                             "word_images": best("word images", "database")}
            record["dither" if dither else "rounded"] = out
            if dither and beside:
                record["beside"] = score_beside(queries, predicted, database, moving)
        if phases:
            record["phases"] = score_phases(acp, queries, database, moving, phases)
        scored[(painting, share, k)] = {x: record[x] for x in ("dither", "rounded", "phases",
                                                              "beside")
                                        if x in record}
        records.append(record)
    return records


def table(records):
    lines = ["| fold | superpixels x words, mass, members (painting) | frames | better direct | way "
             "| rounded: per seed | spread | dithered: per seed | spread "
             "| flat blocks rounded / dithered |", "|---|---|---|---|---|---|---|---|---|---|"]
    groups = {}
    for r in records:
        what = (f"{r.get('n_segments', '?')} x {r.get('n_words', '?')}, {r.get('mass', '?')}, "
                f"{r.get('n_vocabularies', 1)}")
        if r.get("painting", "translation") != "translation":
            what += f", {r['painting']} painting"
        if r.get("source_share"):
            what += f", source share {r['source_share']:g}"
        if r.get("n_neighbors", 1) != 1:
            what += f", {r['n_neighbors']} neighbours"
        if r.get("setting", {}).get("still_threshold") is not None:
            what += f", still pairs left out ({r['setting']['still_threshold']:g})"
            if r["setting"].get("still_out_of") is not None:
                what += f" of the {r['setting']['still_out_of']}"
        groups.setdefault((r["fold"], what), []).append(r)
    for (fold, what), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["seed"])
        for frames in ("all", "moving"):
            for way in ("database", "queries", "word_images"):
                a = [r["rounded"][frames][way] for r in rs if "rounded" in r]
                b = [r["dither"][frames][way] for r in rs]
                rounded = [r["rounded"]["flat_blocks"] for r in rs if "rounded" in r]
                flat = (f"{np.mean(rounded):.4f}" if rounded else "-") + (
                    f" / {np.mean([r['dither']['flat_blocks'] for r in rs]):.4f}")
                per = " ".join(f"{v:.3f}" for v in a) or "-"
                spread = f"{max(a) - min(a):.3f}" if a else "-"
                lines.append(f"| {fold} | {what} | {frames} | {rs[0]['dither'][frames]['direct']:.3f} | {way} "
                             f"| {per} | {spread} "
                             f"| {' '.join(f'{v:.3f}' for v in b)} | {max(b) - min(b):.3f} | {flat} |")
    return "\n".join(lines)


def _seed_groups(records, field):
    """``(fold, setting, records in seed order)`` of the records holding ``field``, one
    group a fold and setting (the setting as JSON, without ``field`` and the unset keys),
    in order."""
    groups = {}
    for r in records:
        if field in r:
            groups.setdefault((r["fold"], json.dumps(
                {k: v for k, v in r["setting"].items() if v is not None and k != field},
                sort_keys=True)), []).append(r)
    return [(fold, what, sorted(rs, key=lambda r: r["seed"]))
            for (fold, what), rs in sorted(groups.items())]


def phase_table(records):
    """Per fold and setting: every seed's spread over the dither's phases (one model's
    max F moving with an imperceptible change), and the spread over seeds of the seeds'
    means over the phases (what is left of the lottery once the phase is averaged)."""
    lines = ["| fold | setting | frames | way | seeds' spread at spacp's phase "
             "| spread over the phases, seed by seed | the seeds' means over the phases: spread |",
             "|---|---|---|---|---|---|---|"]
    for fold, what, rs in _seed_groups(records, "phases"):
        for frames in ("all", "moving"):
            for way in ("database", "queries"):
                own = [r["dither"][frames][way] for r in rs]
                per = [[r["dither"][frames][way]] + [v[frames][way] for k, v in
                       r["phases"].items() if k != "0,0"] for r in rs]
                spreads = " ".join(f"{max(v) - min(v):.3f}" for v in per)
                means = [float(np.mean(v)) for v in per]
                lines.append(f"| {fold} | {what} | {frames} | {way} | {max(own) - min(own):.3f} "
                             f"| {spreads} | {max(means) - min(means):.3f} |")
    return "\n".join(lines)


def beside_table(records):
    """Per fold and setting: every seed's prediction matched beside the real frames
    (:func:`score_beside`) against the prediction alone, with the real frames' own score in
    the same arrangement."""
    lines = ["| fold | setting | frames | summer frames as the database (direct) "
             "| translated database (seeds in order) | beside (seeds in order) "
             "| beside - translated, worst / best |", "|---|---|---|---|---|---|---|"]
    for fold, what, rs in _seed_groups(records, "beside"):
        for frames in ("all", "moving"):
            t = [r["beside"][frames]["translated"] for r in rs]
            b = [r["beside"][frames]["beside"] for r in rs]
            d = [y - x for x, y in zip(t, b)]
            lines.append(f"| {fold} | {what} | {frames} | {rs[0]['beside'][frames]['direct']:.3f} "
                         f"| {' '.join(f'{v:.3f}' for v in t)} "
                         f"| {' '.join(f'{v:.3f}' for v in b)} | {min(d):+.3f} / {max(d):+.3f} |")
    return "\n".join(lines)


def figure(data, fold, seeds, path):
    """Real summer and winter, and two seeds' predictions rounded and dithered, with
    SeqSLAM's patch-normalised thumbnails under each, for the fold's frames with the most
    flat blocks in the first seed's rounded predictions."""
    import cv2

    from spacp.experiments import default_predictor
    from spacp.place_recognition._preprocess import patch_normalise, thumbnail

    S, W, train, test, _ = load_fold(data, fold)
    models = []
    for seed in seeds:
        # one member: the models of docs/experiments.md's picture (the default's setting
        # before it took three)
        acp = default_predictor(S[0].shape, len(train), random_state=seed, n_jobs=2,
                                n_vocabularies=1)
        models.append(acp.fit([S[i] for i in train], [W[i] for i in train]))
    models[0].set_params(dither=False)
    rounded = models[0].predict([S[i] for i in test])
    score = [flat_blocks([p]) for p in rounded]
    pick = list(np.argsort(score)[::-1][:2]) + [len(test) // 3, 2 * len(test) // 3]
    rows = []
    for i in pick:
        k = test[i]
        ims = [S[k], W[k]]
        for m in models:
            for dither in (False, True):
                ims.append(m.set_params(dither=dither).predict(S[k]))
        grey = [thumbnail(x, (32, 64)) for x in ims]
        norm = [np.clip((patch_normalise(x).astype(int) - 127) * 40 + 127, 0, 255).astype(np.uint8)
                for x in grey]
        rows += [np.hstack([np.pad(x, 1, constant_values=255) for x in line])
                 for line in (grey, norm)]
    img = cv2.resize(np.vstack(rows), None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(path), img)
    return [int(test[i]) for i in pick]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--folds", type=int, nargs="+", default=list(range(N_FOLDS)))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--out", type=Path, default=Path("lottery.jsonl"))
    p.add_argument("--n-jobs", type=int, default=2)
    p.add_argument("--figure", nargs=4, metavar=("FOLD", "SEED", "SEED", "PATH"))
    p.add_argument("--segments", type=int, default=None)
    p.add_argument("--words", type=_n_words, default=None,
                   help="words a vocabulary, or auto (as many as the descriptors hold, 90 "
                   "a word)")
    p.add_argument("--mass", type=float, nargs="+", default=None,
                   help="translation masses, each scored from the same fit")
    p.add_argument("--vocabularies", type=int, default=None)
    p.add_argument("--pairs", type=int, default=None,
                   help="train on the N pairs just before the fold (a training size)")
    p.add_argument("--painting", nargs="+", choices=("translation", "aligned", "calibrated"),
                   default=None,
                   help="the predictor's paintings, each scored from the same fit")
    p.add_argument("--source-share", type=float, nargs="+", default=None,
                   help="shares of the source word's own patch, each scored from the same fit")
    p.add_argument("--still-out-of", choices=("fit", "vocabularies"), default="fit",
                   help="what --still-threshold leaves the still pairs out of: the whole fit, "
                   "or the vocabularies' k-means only")
    p.add_argument("--still-threshold", type=float, default=None,
                   help="leave the still training pairs out (still_threshold, grey levels)")
    p.add_argument("--neighbors", type=int, nargs="+", default=None, metavar="K",
                   help="soft assignments' n_neighbors (1: the hard words), each scored from "
                   "the same fit")
    p.add_argument("--no-rounded", dest="rounded", action="store_false",
                   help="measure the dithered predictions only")
    p.add_argument("--phases", type=_phase, nargs="+", default=None, metavar="DY,DX",
                   help="also score the dithered predictions with the dither's Bayer matrix "
                   "shifted by each DY,DX (the measurement's resolution: the spread over "
                   "phases of one model); 0,0 is spacp's own")
    p.add_argument("--beside", action="store_true",
                   help="also match the dithered predictions beside the real frames (the "
                   "summer frame and its prediction side by side against the winter frame "
                   "beside itself)")
    a = p.parse_args(argv)
    data = a.data or _default_data()
    if not Path(data).is_dir():
        p.error(f"no frames in {data}: run `spacp fetch nordland` first, or give --data")
    if a.figure:
        fold, s1, s2, path = a.figure
        print("frames", figure(data, int(fold), (int(s1), int(s2)), path))
        return
    if a.still_out_of != "fit" and a.still_threshold is None:
        p.error("--still-out-of needs --still-threshold (which pairs are still)")
    bad = [f for f in a.folds if not 0 <= f < N_FOLDS]
    if bad:
        p.error(f"--folds must be between 0 and {N_FOLDS - 1}, got {bad}")
    if a.mass is not None:
        if not all(0 < m <= 1 for m in a.mass):
            p.error(f"--mass takes translation masses in (0, 1], got {a.mass}")
        a.mass = list(dict.fromkeys(a.mass))  # a mass given twice is scored once
    if a.source_share is not None and not all(0 <= x <= 1 for x in a.source_share):
        p.error(f"--source-share takes shares in [0, 1], got {a.source_share}")
    if a.neighbors is not None and not all(1 <= k <= 64 for k in a.neighbors):
        p.error(f"--neighbors takes word counts in 1..64, got {a.neighbors}")
    if a.pairs is not None:
        from spacp.datasets import load_aligned

        n = len(load_aligned(data)["summer"])
        most = min(len(train) for train, _ in folds(n))
        if not 2 <= a.pairs <= most:
            p.error(f"--pairs must be between 2 and {most} (a fold's training pairs), "
                    f"got {a.pairs}")
    if a.vocabularies is None:  # the default's, named: records of another default differ
        a.vocabularies = default_members(data)
    if a.neighbors is None:  # and its soft assignment's count, named the same way
        a.neighbors = [default_neighbors(data)]
    done = {}
    if a.out.exists():
        for r in read_records(a.out):
            done[_key(r)] = r
    paintings = list(dict.fromkeys(_painting(x) for x in a.painting or [None]))
    shares = list(dict.fromkeys(_share(x) for x in a.source_share or [None]))
    neighbors = list(dict.fromkeys(_neighbors(k) for k in a.neighbors or [None]))
    # (mass, painting, share) triples, with the soft assignment's count fourth only where
    # one is asked for
    combos = [(m, x, y) + ((k,) if k is not None else ()) for m in a.mass or [None]
              for x in paintings for y in shares for k in neighbors]
    settings = [{**_setting(a), "mass": c[0], "painting": c[1], "source_share": c[2],
                 **({"n_neighbors": c[3]} if len(c) > 3 else {})} for c in combos]
    for fold in a.folds:
        for seed in a.seeds:
            keys = [_key({"fold": fold, "seed": seed, "setting": s}) for s in settings]
            todo = [c for c, key in zip(combos, keys) if key not in done]
            if not todo:
                continue
            for r in run_one(data, fold, seed, a.n_jobs, settings[0], a.rounded, todo,
                             phases=settings[0].get("phases"),
                             **({"beside": True} if settings[0].get("beside") else {})):
                done[_key(r)] = r
                with open(a.out, "a") as fh:
                    fh.write(json.dumps(r) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
                print(json.dumps(r), flush=True)
    wanted = {_key({"fold": 0, "seed": 0, "setting": s})[2:] for s in settings}
    chosen = [r for k, r in done.items() if k[0] in a.folds and k[1] in a.seeds
              and k[2:] in wanted]
    print(table(chosen))
    if a.phases:
        print(phase_table(chosen))
    if a.beside:
        print(beside_table(chosen))


if __name__ == "__main__":
    main()
