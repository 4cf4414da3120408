"""The ``spacp`` command line: a thin layer over the library's functions."""

import argparse
import contextlib
import os
import sys
from pathlib import Path

from ._version import __version__

# light: every command imports what it runs inside its own function, so that `spacp --help`
# and `spacp --version` load no numerical library (0.6 s, against 6 s for the modules the
# commands use, measured on the 2-core development machine); docs/architecture.md


def _size(text):
    """--size: WIDTHxHEIGHT for every command, as (height, width)."""
    from ._io import check_image_pixels
    from ._validation import parse_size

    try:
        height, width = parse_size(text, "--size")
        check_image_pixels(width, height, f"--size {text}")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return height, width


def _cmd_route(args):
    from ._io import check_folder_path, folder_lock

    out = Path(args.out)
    check_folder_path(out, "--out")
    with folder_lock(out, "--out"):
        return _route_locked(args, out)


def _route_locked(args, out):
    """``spacp route`` under the lock of ``--out``: each condition folder records what made
    its frames (the route's size and seed, the condition): a rerun keeps the frames of the
    same route, redoes (or removes) those spacp made for another, and refuses files that
    spacp did not make."""
    import numpy as np

    from ._imaging import image_grid
    from ._io import remove_stale_temporaries, write_image_hashed
    from ._progress import Progress
    from ._provenance import OutputRecord
    from .datasets import make_route
    from .datasets.nordland import FRAMES_MANIFEST, RECORD_EVERY

    route = make_route(
        n_frames=args.n_frames, image_size=args.size, conditions=args.conditions,
        random_state=args.seed, lazy=True,
    )
    identity = {"route_size": list(args.size), "route_seed": args.seed}
    records = {c: OutputRecord(out / c, FRAMES_MANIFEST, dict(identity, condition=c), "frame")
               for c in route.conditions}
    montage = out / "montage.png"
    montage_record = OutputRecord(out, ".spacp-route.json", dict(
        identity, conditions=list(route.conditions), n_frames=route.n_frames), "route")
    paths = {c: [out / c / f"{name}.png" for name in route[c].names] for c in route.conditions}
    states = {}
    for path, record in [(p, records[c]) for c in route.conditions for p in paths[c]] + [
            (montage, montage_record)]:
        states[path] = record.status(path)
        if states[path] == "foreign":
            raise ValueError(f"{path} is in the way: a file that spacp did not write for a "
                             "route (or that changed since); move it away, or give another --out")
    written = skipped = replaced = 0
    with Progress(route.n_frames, "route", enabled=not args.quiet) as bar:
        for c in route.conditions:
            remove_stale_temporaries(out / c)
        for b in range(0, route.n_frames, RECORD_EVERY):
            block = range(b, min(b + RECORD_EVERY, route.n_frames))
            for c in route.conditions:
                todo = [paths[c][i] for i in block if states[paths[c][i]] != "keep"]
                if todo:
                    records[c].pending(todo)
            try:
                for i in block:
                    for c in route.conditions:  # frame-major: the conditions share the geometry
                        path = paths[c][i]
                        if states[path] == "keep":  # an earlier, interrupted run wrote it
                            skipped += 1
                        else:
                            records[c].done(path, write_image_hashed(path, route[c][i]))
                            written += 1
                            replaced += states[path] == "ours"
                    bar.update()
            finally:  # (interrupted too: the frames written so far are vouched for)
                for c in route.conditions:
                    records[c].save()
    for c in route.conditions:  # frames spacp made for another route, beyond this one's
        record, names = records[c], {p.name for p in paths[c]}
        if not record.same:
            for name in [n for n in record.old if n not in names]:
                if record.removable(out / c / name):
                    (out / c / name).unlink()
                    replaced += 1
    places = np.unique(np.linspace(0, route.n_frames - 1, min(4, route.n_frames)).astype(int))
    grid = image_grid(
        [[route[c][i] for c in route.conditions] for i in places],
        col_labels=list(route.conditions), row_labels=[f"place {i}" for i in places],
    )
    montage_record.pending([montage])
    montage_record.done(montage, write_image_hashed(montage, grid))
    montage_record.save()
    note = f"; replaced {replaced} files of a route with other settings" if replaced else ""
    print(f"wrote {written} frames ({skipped} already there) of {len(route.conditions)} "
          f"conditions to {out}/<condition>/, and {montage}{note}")
    return 0


def _cmd_extract(args):
    from .datasets import extract_frames

    files = extract_frames(
        args.video, args.out_dir, fps=args.fps, start=args.start, duration=args.duration,
        size=args.size[::-1], verbose=0 if args.quiet else 1,
    )
    if not files:
        raise ValueError(f"{args.video} gave no frames (is it a video, and does --start lie "
                         "before its end?)")
    print(f"{len(files)} frames in {args.out_dir}")
    return 0


_EXPERIMENTS = {
    "seqslam-sequence-lengths": "seqslam_sequence_lengths",
    "brief-gist-variants": "brief_gist_variants",
    "parameter-sweep": "parameter_sweep",
    "season-pairs": "season_pairs",
}


def _fraction_or_count(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of frames or a fraction, got {text!r}") from None
    if not 0 < value < float("inf"):  # inf and nan too
        raise argparse.ArgumentTypeError(f"expected a positive, finite number of frames or "
                                         f"fraction of them, got {text!r}")
    return int(value) if value >= 1 and value == int(value) else value


def _fraction(text, name, *, above_zero, other=""):
    """A number in [0, 1] (``above_zero``: in (0, 1]) for ``--name``; -0 is 0. ``other``
    names what else the option takes, for the message."""
    expected = f"{other}a number in {'(0, 1]' if above_zero else '[0, 1]'}"
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not (0 < value if above_zero else 0 <= value) or not value <= 1:
        raise argparse.ArgumentTypeError(f"{name} must be {expected}, got {text!r}")  # nan too
    return value + 0.0  # -0.0 + 0.0 is 0.0: what is recorded reads as the number it is


def _mass(text):
    if text.strip().lower() == "wta":  # as float() reads " 0.5 ": spaces around it
        return "wta"
    return _fraction(text, "mass", above_zero=True, other="'wta' or ")


def _share(text):
    return _fraction(text, "the source share", above_zero=False)


def _neighbors(text):
    """--neighbors: a soft assignment's word count, an integer in [1, 64]."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not 1 <= value <= 64:
        raise argparse.ArgumentTypeError(f"expected an integer in [1, 64] (1: the paper's "
                                         f"one word a superpixel), got {text!r}")
    return value


def _still_threshold(text):
    """--still-threshold: grey levels (of 255) in [0, 255]; -0 is 0."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0 <= value <= 255:  # nan fails both
        raise argparse.ArgumentTypeError(f"expected grey levels in [0, 255] (e.g. 2), got "
                                         f"{text!r}")
    return value + 0.0  # -0.0 + 0.0 is 0.0, as _fraction's


def _n_words(text):
    """--n-words: a positive number of words, or auto (HierarchicalVocabulary's)."""
    if text == "auto":
        return text
    try:
        return _positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a positive number of words or auto, got "
                                         f"{text!r}") from None


def _int_in(lowest, highest, expected):
    """An argparse type: an integer from ``lowest`` to ``highest`` (None: no bound),
    ``expected`` naming it."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if value < lowest or (highest is not None and value > highest):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
        return value
    return parse


_positive = _int_in(1, None, "a positive integer")
_non_negative = _int_in(0, None, "an integer >= 0")
_seed = _int_in(0, 2**32 - 1, "an integer from 0 to 4294967295")


def _n_jobs(text):
    """--n-jobs: joblib's count (-1 all cores, -2 all but one, ...), never 0."""
    value = _int_in(-(2**31), 2**31 - 1, "a number of jobs (1, 2, ... or -1 for all cores)")(text)
    if value == 0:
        raise argparse.ArgumentTypeError("expected a number of jobs (1, 2, ... or -1 for all "
                                         "cores), got 0")
    return value


def _vocabularies(text):
    """--vocabularies: a number of members the predictor takes (1..MAX_VOCABULARIES)."""
    from .predictor import MAX_VOCABULARIES

    return _int_in(1, MAX_VOCABULARIES, f"an integer from 1 to {MAX_VOCABULARIES}")(text)


def _frame_range(text):
    """--frames: START:STOP (STOP excluded; START: to the last frame) or one frame number."""
    from .datasets import N_SOURCE_FRAMES

    try:
        if ":" in text:
            start, stop = text.split(":", 1)
            frames = range(int(start or 0), int(stop) if stop.strip() else N_SOURCE_FRAMES)
        else:
            frames = range(int(text), int(text) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:STOP or a frame number, got {text!r}") from None
    if not frames:
        raise argparse.ArgumentTypeError(f"{text!r} holds no frame (STOP must exceed START)")
    return frames


def _fetch(args, frames=None, n_jobs=4, quiet=False):
    """fetch_nordland for a command; None (after printing the error) when it failed in a
    way the command's messages do not cover (the network, pooch missing)."""
    from .datasets import fetch_nordland

    try:
        return fetch_nordland(data_home=args.data_home, base_url=args.base_url, frames=frames,
                              n_jobs=n_jobs, retries=args.retries, timeout=args.timeout,
                              verbose=0 if quiet else 1)
    except (ConnectionError, ImportError) as exc:
        print(f"spacp {args.command}: error: {exc}", file=sys.stderr)
        return None


def _cmd_fetch(args):
    folder = _fetch(args, frames=args.frames, n_jobs=args.n_jobs, quiet=args.quiet)
    if folder is None:
        return 2
    print(f"{folder}: the Nordland 64x32 frames (summer/, winter/); run the demo on them "
          f"with `spacp demo --data nordland"
          f"{'' if args.data_home is None else ' --data-home ' + str(args.data_home)}`")
    return 0


def _demo_data(args):
    """--data: a folder, or "nordland" (the frames of the docs' tables, fetched if missing)."""
    if args.data != "nordland":
        return args.data
    from .datasets import TABLE_FRAMES, load_nordland

    folder = _fetch(args, frames=TABLE_FRAMES, quiet=args.quiet)
    if folder is None:
        return None
    from .datasets import AlignedDataset

    dataset = load_nordland(folder.name, data_home=folder.parent, frames=TABLE_FRAMES)
    return AlignedDataset(dataset.sequences, name=f"{folder}, frames {TABLE_FRAMES.start:05d}"
                          f"-{TABLE_FRAMES.stop - 1:05d} (the {len(TABLE_FRAMES)} pairs of "
                          "the docs' tables)")


def _cmd_demo(args):
    from .demo import run_demo

    params = _predictor_params(args)
    data = _demo_data(args)
    if data is None and args.data == "nordland":  # the fetch failed (and said why)
        return 2
    res = run_demo(data=data, out=args.out, source=args.source, target=args.target,
                   train=args.train, n_frames=args.n_frames, image_size=args.size,
                   translate=args.translate, predictor=params,
                   n_jobs=args.n_jobs, quiet=args.quiet, random_state=args.seed)
    print(res["summary"])
    print(res["table"])
    print()
    print(res["metrics_table"])
    for line in res["warnings"]:
        print(line, file=sys.stderr)
    print(f"report: {Path(args.out) / 'report.html'} ({res['timings_seconds']['total']:.0f} s)")
    return 0


def _cmd_fit(args):
    from ._io import cache_folder, check_not_an_input, check_writable, real_path
    from .datasets import load_aligned
    from .experiments import default_predictor
    from .persistence import save

    params = _predictor_params(args)
    out = Path(args.output)
    try:
        check_writable(out)
    except ValueError as exc:
        raise ValueError(f"-o: {exc}") from None
    check_not_an_input(out, [("--source", args.source), ("--target", args.target)], "-o")
    cache = Path(args.cache) if args.cache else out.with_name(out.name + ".cache")
    # resolved (.. and symbolic links followed): the same path written two ways is one
    where_out, where_cache = real_path(out.absolute()), real_path(cache.absolute())
    if where_cache == where_out or where_out in where_cache.parents:
        raise ValueError(f"-o {out} and --cache {cache} are the same path (or the cache lies "
                         "inside the model file's path): give the cache another folder")
    if where_cache in where_out.parents and not args.keep_cache:  # (a rerun: "not empty")
        raise ValueError(f"-o {out} lies inside --cache {cache}, which spacp empties after "
                         "the fit: write the model file elsewhere (or keep the cache, "
                         "--keep-cache)")
    pairs = load_aligned({"--source": args.source, "--target": args.target},
                         on_error=args.on_error)
    X, y = pairs["--source"], pairs["--target"]
    _report_skipped(X, y)
    with contextlib.ExitStack() as stack:
        try:  # locked: one run a cache at a time; a folder not spacp's own is refused
            stack.enter_context(cache_folder(cache, keep=args.keep_cache))
        except ValueError as exc:
            raise ValueError(f"--cache: {exc}") from None
        acp = default_predictor(X.image_shape, len(X), random_state=args.seed,
                                memory=str(cache), n_jobs=args.n_jobs,
                                verbose=0 if args.quiet else 1)
        acp.set_params(**params, dither=args.dither)
        acp.fit(X, y)
        # the model file neither points at the cache nor depends on --n-jobs or --quiet
        acp.set_params(memory=None, verbose=0, n_jobs=None)
        height, width = X.image_shape[:2]
        training = {"source": str(args.source), "target": str(args.target), "pairs": len(X),
                    "image_size": f"{width}x{height}", "seed": args.seed}
        if acp.still_threshold is not None:  # still_pairs_ index the pairs read: name them
            training["still_pairs"] = [X.names[int(i)] for i in acp.still_pairs_]
        save(acp, out, training=training)
    still = len(acp.still_pairs_)
    out_of = " of the vocabularies' k-means" if acp.still_out_of == "vocabularies" else ""
    left_out = f" ({still} still ones left out{out_of})" if still else ""
    print(f"wrote {out}: {len(X)} training pairs{left_out}, "
          f"{acp.vocabulary_source_.n_words_} source and "
          f"{acp.vocabulary_target_.n_words_} target words, "
          f"{acp.get_params()['segmenter__n_segments']} superpixels an image, "
          f"{acp.n_vocabularies} member{'s' if acp.n_vocabularies > 1 else ''} "
          f"(--vocabularies)")
    return 0


def _short(value, most=6):
    """A training summary's value as ``spacp info`` prints it: a long list by its length,
    first and last items."""
    if isinstance(value, list) and len(value) > most:
        head = ", ".join(map(repr, value[:most // 2]))
        return f"[{len(value)} items: {head}, ..., {value[-1]!r}]"
    return repr(value)


def _report_skipped(*sequences):
    for seq in sequences:
        for path, reason in seq.skipped:
            print(f"skipped {path}: {reason}", file=sys.stderr)


def _load_predictor(path, trust_pickle, what):
    """The AppearanceChangePredictor of a model file, or a clear error naming what the
    file holds instead (a place matcher, a bare stage)."""
    from .persistence import load
    from .predictor import AppearanceChangePredictor

    model = load(path, trust_pickle=trust_pickle)
    if not isinstance(model, AppearanceChangePredictor):
        kind = type(model).__name__
        raise ValueError(f"{path} holds a {kind}, not an appearance change predictor: {what} "
                         "needs a model written by `spacp fit` (an AppearanceChangePredictor)")
    if not hasattr(model, "dictionary_"):
        raise ValueError(f"{path} holds an AppearanceChangePredictor that was never fitted: "
                         f"{what} needs a trained model (`spacp fit` writes one)")
    return model


def _say(text):
    """A line of ``spacp info``: what the file put into it (a version, a class name, a
    summary's key) with its control characters escaped, so that a file cannot write to
    the terminal (``\x1b[2K``, a carriage return, a line of its own)."""
    from ._io import printable

    print(printable(text))


def _cmd_info(args):
    import math

    import numpy as np

    from .persistence import read_manifest

    m = read_manifest(args.model)
    arrays = m["arrays"]
    total = sum(math.prod(e["shape"]) * np.dtype(e["dtype"]).itemsize
                for e in arrays.values())  # math.prod: numpy's would wrap around
    _say(f"{args.model}: spacp model file, format version {m['format_version']}, written by "
          f"spacp {m['spacp_version']}, {m['file_bytes']:,} bytes ({len(arrays)} arrays, "
          f"{total:,} bytes of array data)")
    if m.get("training"):
        _say("training: " + ", ".join(f"{k}={_short(v)}" for k, v in m["training"].items()))
    try:
        _print_node(m["model"], arrays, "model", 0)
        _print_prediction_settings(m["model"])
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{args.model}: the manifest's estimator tree is malformed ({exc!r}); "
                         "spacp.load would refuse the file") from None
    return 0


def _print_prediction_settings(node):
    """For a fitted predictor: the settings its predictions use. The translation mass is
    the ``dictionary`` parameter's, read at prediction time (``set_params(dictionary__mass=)``
    after fit is honoured), not the one the fitted ``dictionary_`` was made with."""
    from ._model_format import params_before
    from .predictor import AppearanceChangePredictor

    params, state = node.get("params") or {}, node.get("state") or {}
    if node.get("class") != "AppearanceChangePredictor" or "dictionary_" not in state:
        return
    dictionary = params.get("dictionary")
    if dictionary is None:  # predictions use the default stage's mass, as the model does
        mass, whose = AppearanceChangePredictor()._stage("dictionary").mass, "the default dictionary's"
    else:
        mass, whose = dictionary["estimator"]["params"]["mass"], "dictionary's"
    # a file written before dither existed predicts rounded: the value it loads with
    dither = params.get("dither", params_before(AppearanceChangePredictor, params).get("dither"))
    members = 1 + len((state.get("extra_dictionaries_") or {}).get("estimators") or [])
    painting = params.get("painting", "translation")  # a file before it: the paper's
    # the aligned painting mixes no target words: no mass
    used = "mass not used" if painting == "aligned" else f"mass={_plain(mass)} ({whose})"
    # a file holding no aligned patches (written before them, or an inverse() set to
    # paint them) cannot paint them: say so, rather than name a painting its predictions
    # refuse
    refused = (" (but the file holds no aligned patches: predicting refuses it; `spacp "
               "predict --painting translation` predicts)" if painting in ("aligned", "calibrated")
               and state.get("aligned_patches_") is None else "")
    share = params.get("source_share", 0.0)  # a file before it: the painting alone
    neighbors = params.get("n_neighbors", 1)  # a file before it: the descent's one word
    _say(f"predictions: {used}, dither={_plain(dither)}"
          f", {f'{members} members averaged' if members > 1 else '1 member'}"
          f", painting={_plain(painting)}{refused}"
          f"{f', source_share={_plain(share)}' if share else ''}"
          f"{f', n_neighbors={_plain(neighbors)}' if neighbors != 1 else ''}")


def _plain(value):
    """A manifest value as it reads in Python (tuples and dicts untagged)."""
    if isinstance(value, dict) and len(value) == 1:
        (tag, inner), = value.items()
        if tag == "tuple":
            return "(" + ", ".join(_plain(v) for v in inner) + ("," if len(inner) == 1 else "") + ")"
        if tag == "dict":
            return "{" + ", ".join(f"{k!r}: {_plain(v)}" for k, v in inner.items()) + "}"
        if tag == "estimator":
            return inner.get("class", "?") + "(...)"
        if tag == "array":
            return f"<array {inner}>"
    if isinstance(value, list):
        return "[" + ", ".join(_plain(v) for v in value) + "]"
    return repr(value)


def _print_params_before(node, pad):
    """Parameters added after the file was written, with the value it loads (and so
    predicts) with: a model file of spacp 0.1 has no ``dither`` and predicts rounded."""
    from ._model_format import params_before, registered_class

    before = params_before(registered_class(node.get("class")), node.get("params", {}))
    if before:
        _say(f"{pad}  not in the file (it predates them), loaded as: "
              + ", ".join(f"{k}={v!r}" for k, v in before.items()))


def _print_node(node, arrays, name, depth):
    import numpy as np

    pad = "  " * depth
    state = node.get("state") or {}
    _say(f"{pad}{name}: {node.get('class')}{'' if state else ' (no fitted state)'}")
    simple = {k: v for k, v in node.get("params", {}).items()
              if not (isinstance(v, dict) and "estimator" in v)}
    if simple:
        _say(f"{pad}  params: " + ", ".join(f"{k}={_plain(v)}" for k, v in simple.items()))
    _print_params_before(node, pad)
    for key, value in node.get("params", {}).items():
        if isinstance(value, dict) and "estimator" in value:
            _print_node(value["estimator"], arrays, key, depth + 1)
    for key, value in state.items():
        if isinstance(value, dict) and "estimator" in value:
            _print_node(value["estimator"], arrays, key, depth + 1)
        elif isinstance(value, dict) and isinstance(value.get("estimators"), list):
            if not value["estimators"]:
                _say(f"{pad}  {key}: none")
            for i, inner in enumerate(value["estimators"]):
                _print_node(inner, arrays, f"{key}[{i}]", depth + 1)
        elif isinstance(value, dict) and isinstance(value.get("arrays"), list):
            shapes = ["x".join(map(str, arrays[a["array"]]["shape"])) for a in value["arrays"]]
            _say(f"{pad}  {key}: " + (f"{len(shapes)} arrays {', '.join(shapes)}" if shapes
                                       else "none"))
        elif isinstance(value, dict) and "array" in value:
            e = arrays[value["array"]]
            _say(f"{pad}  {key}: {np.dtype(e['dtype']).name} array "
                  f"{'x'.join(map(str, e['shape'])) or 'scalar'}")
        elif isinstance(value, dict) and "csr" in value:
            c = value["csr"]
            _say(f"{pad}  {key}: sparse {c['shape'][0]}x{c['shape'][1]}, "
                  f"{arrays[c['data']]['shape'][0]:,} stored values")
        else:
            _say(f"{pad}  {key}: {_plain(value)}")


def _cmd_convert(args):
    from .persistence import convert

    out = convert(args.old, args.new, trust_pickle=args.trust_pickle)
    print(f"wrote {out} in spacp's model format (format version 1)")
    return 0


def _cmd_predict(args):
    from ._prediction_folder import predict_folder

    model = _load_predictor(args.model, args.trust_pickle, "spacp predict")
    written, kept, _ = predict_folder(model, args.model, args.in_dir, args.out_dir,
                                      mass=args.mass, painting=args.painting,
                                      source_share=args.source_share,
                                      n_neighbors=args.neighbors, n_jobs=args.n_jobs, quiet=args.quiet,
                                      on_error=args.on_error, overwrite=args.overwrite)
    print(f"predicted {written} images into {args.out_dir} ({kept} already there, made by "
          "this model from the same inputs)")
    return 0


def _cmd_evaluate(args):
    import json

    from ._io import check_not_an_input, check_writable, write_bytes_atomic
    from .datasets import load_sequence

    if args.out:
        try:
            check_writable(args.out)
        except ValueError as exc:
            raise ValueError(f"--out: {exc}") from None
        check_not_an_input(args.out, [("--database", args.database),
                                      ("--queries", args.queries), ("--model", args.model),
                                      ("--ground-truth", args.ground_truth),
                                      ("--predictions", args.predictions)], "--out")
    # the model first: a file of the wrong kind is refused before any work
    args.loaded_model = (_load_predictor(args.model, args.trust_pickle, "spacp evaluate --model")
                         if args.model else None)
    database, queries = load_sequence(args.database), load_sequence(args.queries)
    if args.model:
        _check_predictions_folder(args, queries if args.translate == "queries" else database)
    gt = _evaluation_ground_truth(args, database, queries)
    tolerance = 5 if args.tolerance is None else args.tolerance
    if gt is None and len(queries) != len(database):
        raise ValueError(f"--queries {args.queries} holds {len(queries)} images but --database "
                         f"{args.database} holds {len(database)}: evaluate matches query i "
                         "against database frame i (aligned sequences); for folders that "
                         "are not aligned give --ground-truth")
    keep = None
    if args.moving_only:  # frames that repeat the one before, in either folder, left out
        import numpy as np

        from .datasets import AlignedDataset, still_frames

        still = still_frames(AlignedDataset({"database": database, "queries": queries}))
        keep = np.flatnonzero(~still)
        database, queries = database[keep], queries[keep]
        print(f"moving frames only: {int(still.sum())} still frames of {len(still)} left out")
    way = args.translate if args.model else None
    matcher = _evaluation_matcher(args, way)
    if args.matcher == "seqslam":  # every score "no match": a max F of 0 measuring nothing
        _check_seqslam_matches(args, matcher, len(queries), len(database))
        if args.model:  # and the baseline the other way round, before any prediction
            _check_seqslam_matches(args, matcher, len(database), len(queries),
                                   f" (the other direct baseline matches --database "
                                   f"{args.database} against --queries {args.queries} as "
                                   f"its database)")
    elif args.match_window is not None:
        raise ValueError(f"--match-window is SeqSLAM's, not {args.matcher}'s")
    direct = _matched(args, "direct", matcher, database, queries, tolerance, gt)
    result = {"matcher": args.matcher, "params": dict(matcher.get_params()),
              "database": str(args.database), "queries": str(args.queries),
              "model": args.model, "tolerance": None if gt is not None else tolerance,
              "ground_truth": args.ground_truth,
              "still_frames_left_out": None if keep is None else int(len(still) - len(keep)),
              **_metrics(direct)}
    if args.model:
        result.update(_evaluate_prediction(args, matcher, database, queries, way, direct, keep,
                                           gt, tolerance))
    _print_evaluation(args, result, way, len(queries))
    if args.out:
        write_bytes_atomic(args.out, json.dumps(result, indent=1, default=str).encode())
        print(f"wrote {args.out}")
    return 0


def _check_seqslam_matches(args, matcher, n_query, n_database, what=""):
    """A ValueError naming --ds or --match-window when SeqSLAM can match none of
    ``n_query`` queries against ``n_database`` frames (``what``: which matching)."""
    short = matcher._too_short(n_query, n_database)
    if short:
        raise ValueError(f"--ds {args.ds}{what}: {short}")
    alone = matcher._window_reason(n_database)
    if alone:
        raise ValueError(f"--match-window {matcher.match_window}{what}: {alone}")


def _evaluation_ground_truth(args, database, queries):
    """The GroundTruth of --ground-truth (None: aligned folders), checked against the
    folders and the options that only aligned folders take."""
    if args.ground_truth is None:
        for option, value in (("--radius", args.radius), ("--soft-radius", args.soft_radius)):
            if value is not None:
                raise ValueError(f"{option} is for --ground-truth with a CSV of positions")
        return None
    for option, value in (("--radius", args.radius), ("--soft-radius", args.soft_radius)):
        if value is not None and not 0 <= value < float("inf"):
            raise ValueError(f"{option} must be a finite number >= 0, got {value}")
    if args.radius is not None and args.soft_radius is not None \
            and args.soft_radius < args.radius:
        raise ValueError(f"--soft-radius {args.soft_radius} is smaller than --radius "
                         f"{args.radius}")
    from .datasets import benchmarks

    if args.tolerance is not None:
        raise ValueError("--tolerance is for aligned folders; with --ground-truth the file "
                         "says which database images show every query's place")
    if args.moving_only:
        raise ValueError("--moving-only needs aligned folders (frame i of both showing one "
                         "place); it cannot be used with --ground-truth")
    path = Path(args.ground_truth)
    suffix = path.suffix.lower()
    if suffix != ".csv" and (args.radius is not None or args.soft_radius is not None):
        raise ValueError("--radius and --soft-radius are for a CSV of positions")
    if suffix == ".csv":
        if args.radius is None:
            raise ValueError(f"--ground-truth {path} is a CSV of positions: give --radius "
                             "(metres; 25 is the usual choice)")
        return benchmarks.positions_ground_truth(database, queries, path, args.radius,
                                                 soft_radius=args.soft_radius)
    if suffix == ".npz":
        gt = benchmarks.read_vpr_tutorial_ground_truth(path,
                                                       shape=(len(queries), len(database)))
    elif suffix == ".npy":
        array = benchmarks._read_npy(path)
        if array.dtype == bool or (array.dtype != object and array.ndim == 2
                                   and array.shape[1] != 2):
            from .metrics import GroundTruth  # a matrix (numbers: 0 or 1, checked there)

            try:
                gt = GroundTruth.from_matrix(array)
            except ValueError as exc:
                raise ValueError(f"--ground-truth {path}: {exc}") from None
        else:
            from .metrics import GroundTruth

            positives = benchmarks._positives_of_rows(array, path)
            try:
                gt = GroundTruth.from_lists(positives, len(database))
            except ValueError as exc:  # an index outside the database: name the file
                raise ValueError(f"--ground-truth {path}: {exc}") from None
    else:
        raise ValueError(f"--ground-truth {path}: expected a .npy (VPR-Bench's "
                         "ground_truth_new.npy, or a boolean (query, database) matrix), a "
                         ".npz (VPR_Tutorial's GT.npz: GThard, GTsoft) or a .csv of positions")
    if gt.shape != (len(queries), len(database)):
        hint = (" (transposed? a matrix is (query, database))"
                if gt.shape == (len(database), len(queries)) else "")
        raise ValueError(f"--ground-truth {path} describes {gt.shape[0]} queries and "
                         f"{gt.shape[1]} database images, but --queries {args.queries} holds "
                         f"{len(queries)} and --database {args.database} {len(database)}"
                         + hint)
    return gt


def _evaluation_matcher(args, way):
    from .place_recognition import BriefGist, FabMap, SeqSLAM

    axis = args.enhance if args.enhance != "predicted" else (way or "database")
    window = 10 if args.match_window is None else args.match_window
    return {"seqslam": lambda: SeqSLAM(ds=args.ds, match_window=window, enhance=axis,
                                       n_jobs=args.n_jobs),
            "brief-gist": BriefGist,
            "fabmap": lambda: FabMap(random_state=args.seed)}[args.matcher]()


def _predictions_dir(args):
    return Path(args.predictions) if args.predictions else Path(
        (args.out or "evaluation.json") + ".predicted")


def _check_predictions_folder(args, source):
    """Before any work: the predictions folder is not an input, not a file, and holds no
    images but the predictions of ``source`` (it is read back as a sequence)."""
    from ._io import check_folder_path
    from ._prediction_folder import check_only_predictions

    predicted_dir = _predictions_dir(args)
    check_folder_path(predicted_dir, "--predictions")
    for name, folder in (("--database", args.database), ("--queries", args.queries)):
        if predicted_dir.resolve() == Path(folder).resolve():
            raise ValueError(f"--predictions {predicted_dir} is the {name} folder")
    if not predicted_dir.is_dir():
        return
    check_only_predictions(predicted_dir, {Path(n).stem + ".png" for n in source.names},
                           f"--predictions {predicted_dir}")


def _matched(args, what, matcher, database, queries, tolerance, gt):
    """``aligned_evaluation`` with a progress line on stderr (unless ``--quiet``): one
    matching can take a minute (FAB-MAP on 1,783 pairs: 45 s)."""
    import time

    from .metrics import aligned_evaluation

    if not args.quiet:
        print(f"{what}: {len(queries)} queries against {len(database)} database frames "
              f"({args.matcher}) ...", file=sys.stderr, flush=True)
    t = time.perf_counter()
    out = aligned_evaluation(matcher, database, queries, tolerance, ground_truth=gt)
    if not args.quiet:
        print(f"{what}: done in {time.perf_counter() - t:.1f} s", file=sys.stderr, flush=True)
    return out


def _evaluate_prediction(args, matcher, database, queries, way, direct, keep, gt=None,
                         tolerance=5):
    """The folder of ``way`` predicted with the model (reusing this model's earlier
    predictions), matched, beside both direct baselines; ``keep``: the frames matched
    (None: all)."""
    from ._prediction_folder import file_sha256, predict_folder
    from .datasets import load_sequence

    source = args.queries if way == "queries" else args.database
    predicted_dir = _predictions_dir(args)
    for name, folder in (("--database", args.database), ("--queries", args.queries)):
        if predicted_dir.resolve() == Path(folder).resolve():
            raise ValueError(f"--predictions {predicted_dir} is the {name} folder")
    _, _, targets = predict_folder(args.loaded_model, args.model, source, predicted_dir,
                                   n_jobs=args.n_jobs, quiet=args.quiet,
                                   overwrite=args.overwrite, only_outputs=True,
                                   label="--predictions")
    predicted = load_sequence(predicted_dir)
    position = {name: i for i, name in enumerate(predicted.names)}
    predicted = predicted[[position[t.name] for t in targets]]  # this run's outputs only
    if keep is not None:
        predicted = predicted[keep]
    if way == "queries":
        c = _matched(args, "translated queries", matcher, database, predicted, tolerance, gt)
    else:
        c = _matched(args, "translated database", matcher, predicted, queries, tolerance, gt)
    swapped = _matched(args, "direct, the other way round", matcher, queries, database,
                       tolerance, None if gt is None else gt.transpose())
    best = max(direct[0].max_f_score(), swapped[0].max_f_score())
    return dict(_metrics(c), translate=way, predictions=str(predicted_dir),
                model_sha256=file_sha256(args.model),
                dither=bool(args.loaded_model.dither),  # how the predictions became integers
                n_vocabularies=int(args.loaded_model.n_vocabularies),  # members averaged
                # the painting, the mass it reads (None under "aligned"), the source share
                **args.loaded_model._painting_record(),
                direct=_metrics(direct),
                direct_swapped=_metrics(swapped),
                vs_best_direct=float(c[0].max_f_score() - best))


def _print_evaluation(args, result, way, n_queries):
    what = f"translated {way}" if way else "direct"
    print(f"{args.matcher} ({what}): max F-score {result['max_f']:.3f}, recall at 100% "
          f"precision {result['recall_at_100']:.3f}, AUC {result['average_precision']:.3f}, "
          f"R@1 {result['recall_at_1']:.3f}, R@5 {result['recall_at_5']:.3f} "
          f"({n_queries} queries, "
          + (f"ground truth {args.ground_truth})" if args.ground_truth else
             f"tolerance {5 if args.tolerance is None else args.tolerance} frames)"))
    if not way:
        return
    print(f"direct: max F-score {result['direct']['max_f']:.3f} (database "
          f"{args.database}), {result['direct_swapped']['max_f']:.3f} (database "
          f"{args.queries}); prediction {result['vs_best_direct']:+.3f} over the better")
    if result["vs_best_direct"] < 0:
        other = "database" if way == "queries" else "queries"
        print(f"warning: translated {way} scored below direct matching; try --translate "
              f"{other}, or match directly (docs/experiments.md shows when prediction "
              "helps)", file=sys.stderr)


def _metrics(evaluation):
    curve, recall = evaluation
    return {"max_f": float(curve.max_f_score()),
            "recall_at_100": float(curve.recall_at_precision(1.0)),
            "average_precision": float(curve.average_precision()),
            **{f"recall_at_{k}": float(v) for k, v in recall.items()},
            "curve": {"recall": curve.recall.tolist(), "precision": curve.precision.tolist()}}


def _cmd_experiment(args):
    from . import experiments
    from ._io import atomic_path, check_folder_path, check_writable, write_bytes_atomic
    from .datasets import load_aligned

    params = _predictor_params(args)
    check_folder_path(args.out, "--out")
    for suffix in (".json", ".md", ".png"):
        check_writable(Path(args.out) / f"{args.name}{suffix}")
    if args.data == "nordland":  # the docs' 1,783 pairs, fetched first if missing
        dataset = _demo_data(args)
        if dataset is None:
            return 2
    else:
        dataset = load_aligned(args.data, check="first", on_error=args.on_error)
        _report_skipped(*dataset.sequences.values())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    function = getattr(experiments, _EXPERIMENTS[args.name])
    kwargs = dict(train=args.train, gap=args.gap, memory=str(out / "cache"),
                  n_jobs=args.n_jobs, verbose=0 if args.quiet else 1, random_state=args.seed,
                  translate=args.translate, predictor=params)
    if args.name != "brief-gist-variants":
        kwargs["enhance"] = args.enhance
    if args.name != "season-pairs":
        kwargs.update(source=args.source, target=args.target)
    table = function(dataset, **kwargs)
    stem = out / args.name
    write_bytes_atomic(stem.with_suffix(".json"), table.to_json(indent=1).encode())
    write_bytes_atomic(stem.with_suffix(".md"), (table.to_markdown() + "\n").encode())
    try:
        import matplotlib

        matplotlib.use("Agg")
        ax = table.plot(group="ds" if "ds" in table.columns else None)
        with atomic_path(stem.with_suffix(".png")) as tmp:
            ax.figure.savefig(tmp, dpi=100, format="png")
        plotted = f", {stem.with_suffix('.png')}"
    except ImportError:
        plotted = " (no plot: matplotlib is not installed)"
    print(table.to_markdown())
    print(f"wrote {stem.with_suffix('.json')}, {stem.with_suffix('.md')}{plotted}")
    return 0


def _translate_option(p, what):
    p.add_argument("--translate", choices=["database", "queries"], default="database",
                   help=f"which sequence is predicted into the other's condition: the database "
                   f"(default; the way that helps on the real Nordland frames) or the "
                   f"queries; {what}")


def _predictor_options(p):
    """The options that change the default predictor (``spacp fit``, ``demo``,
    ``experiment``); :func:`_predictor_params` reads them."""
    g = p.add_argument_group("predictor", "change the default predictor "
                             "(spacp.experiments.default_predictor for the frames and the "
                             "training pairs)")
    g.add_argument("--n-superpixels", type=_positive, default=None, metavar="N",
                   help="superpixels an image (default: 1000 at 854x480, fewer on small frames)")
    g.add_argument("--n-words", type=_n_words, default=None, metavar="N",
                   help="words a vocabulary, or auto: as many as the training descriptors "
                   "hold, 90 a word (default: 10000, fewer with few training pairs)")
    g.add_argument("--mass", type=_mass, default=None, metavar="M",
                   help="translation mass: wta or a number in (0, 1] (default: 1.0 at 854x480, 0.75 on "
                   "smaller frames)")
    g.add_argument("--vocabularies", type=_vocabularies, default=None, metavar="K",
                   help="vocabulary pairs, each its own seed and dictionary, whose "
                   "predictions are averaged (default: 3 below 854x480, 1 at 854x480; 1 is "
                   "the paper's single model; fit time grows with it, the description of the "
                   "images does not)")
    g.add_argument("--painting", choices=["translation", "aligned", "calibrated"], default=None,
                   help="what a prediction paints into a superpixel: translation (default, the "
                   "paper's: the target word patches mixed by the dictionary), aligned (the "
                   "target frames' mean over the source word's training superpixels; the mass "
                   "is not used) or calibrated (the aligned patch times the ratio of the "
                   "mass's mix to the full mix); read at prediction time, `spacp predict "
                   "--painting` changes it")
    g.add_argument("--source-share", type=_share, default=None, metavar="S",
                   help="share of the source word's own patch mixed into what every "
                   "superpixel is painted with (default 0: the painting alone, the paper's; 1: "
                   "the word images); read at prediction time, `spacp predict --source-share` "
                   "changes it")
    g.add_argument("--neighbors", type=_neighbors, default=None, metavar="K",
                   help="soft assignment: paint every superpixel with the kernel-weighted mix "
                   "of what its K nearest source words paint (default: 9 below 854x480; 1 "
                   "at 854x480, its word by the tree's descent, the paper's); read at "
                   "prediction time, `spacp predict --neighbors` changes it")
    g.add_argument("--still-threshold", type=_still_threshold, default=None, metavar="T",
                   help="leave out the training pairs where the camera stood (a station "
                   "stop): a pair whose thumbnail differs from the previous pair's by less "
                   "than T grey levels at the mean, in either condition (2 is "
                   "spacp.datasets.still_frames's threshold); the first pair of a stop is kept "
                   "(default: every pair, the paper's)")
    g.add_argument("--still-out-of", choices=("fit", "vocabularies"), default=None,
                   help="what --still-threshold leaves the still pairs out of: the whole fit "
                   "(default), or the vocabularies' k-means only (every pair still counted "
                   "into the word patches and the dictionary)")


def _predictor_params(args):
    """The default predictor's parameters the options of :func:`_predictor_options` set;
    refuses ``--still-out-of`` without ``--still-threshold`` (no pair would be still: the
    option would change nothing). The commands read them before anything else."""
    if args.still_out_of is not None and args.still_threshold is None:
        raise ValueError("--still-out-of needs --still-threshold (which pairs are still); "
                         "without it every pair is fitted on")
    names = {"n_superpixels": "segmenter__n_segments", "n_words": "vocabulary__n_words",
             "mass": "dictionary__mass", "vocabularies": "n_vocabularies",
             "painting": "painting", "source_share": "source_share",
             "neighbors": "n_neighbors",
             "still_threshold": "still_threshold", "still_out_of": "still_out_of"}
    return {param: getattr(args, option) for option, param in names.items()
            if getattr(args, option) is not None}


def _run_options(p, seed=True, on_error=False):
    """The options every long-running command shares."""
    p.add_argument("--n-jobs", type=_n_jobs, default=None,
                   help="parallel jobs (joblib; default: one)")
    if seed:
        p.add_argument("--seed", type=_seed, default=0, help="random seed (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    if on_error:
        p.add_argument("--on-error", choices=["raise", "skip"], default="raise",
                       help="an unreadable image: stop with an error naming it (default), "
                       "or skip it with a warning")


def build_parser():
    """The argument parser of the ``spacp`` command (used by the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog="spacp",
        description="Superpixel-based appearance change prediction for place recognition "
        "across seasons.",
    )
    parser.add_argument("--version", action="version", version=f"spacp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_demo(sub)
    _add_fit(sub)
    _add_predict(sub)
    _add_evaluate(sub)
    _add_experiment(sub)
    _add_route(sub)
    _add_extract_frames(sub)
    _add_fetch(sub)
    _add_model_file_commands(sub)
    from ._localise import add_parsers as _add_localise  # spacp map, spacp localise

    _add_localise(sub)
    return parser


def _data_home_options(p):
    p.add_argument("--data-home", default=None, metavar="DIR",
                   help="where the fetched data sets live (default: $SPACP_DATA, else the "
                   "platform's cache folder, ~/.cache/spacp on Linux)")
    p.add_argument("--base-url", default=None, metavar="URL",
                   help="where to download from: an address serving the source repository's "
                   "files (default: the public repository at the pinned commit)")
    p.add_argument("--retries", type=int, default=2, metavar="N",
                   help="further attempts at a file whose download failed (default: 2)")
    p.add_argument("--timeout", type=float, default=60, metavar="SECONDS",
                   help="seconds to wait for the server to connect or send more of a file "
                   "(default: 60)")


def _add_fetch(sub):
    p = sub.add_parser("fetch", help="download the real Nordland 64x32 frames, verified",
                       description="Download the 3,576 summer/winter pairs of 64x32 Nordland "
                       "frames (about 18 MB; NRK, CC BY) from their public source into "
                       "DATA_HOME/nordland_64x32/{summer,winter}/, every file checked against "
                       "the SHA-256 that ships with spacp. An interrupted fetch resumes; once "
                       "every file is there, nothing is downloaded.")
    p.add_argument("dataset", choices=["nordland"])
    _data_home_options(p)
    p.add_argument("--frames", type=_frame_range, default=None, metavar="START:STOP",
                   help="only these frames (STOP excluded, START: to the last; default: all "
                   "3,576), e.g. 17:1800 for the 1,783 pairs the docs' tables were measured on")
    p.add_argument("--n-jobs", type=_positive, default=4,
                   help="files downloaded at a time (default: 4)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_fetch)


_TRUST_HELP = ("also read a model file written before spacp's safe format (a pickle): "
               "LOADING A PICKLE RUNS CODE FROM THE FILE, so only for files you trust")


def _add_model_file_commands(sub):
    p = sub.add_parser("info", help="what a model file holds, without loading it",
                       description="Print a model file's classes, parameters, array sizes, "
                       "format version, the spacp version that wrote it and the training "
                       "data's summary (if recorded), without loading its arrays.")
    p.add_argument("model")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("convert", help="rewrite an old (pickle) model file in the safe format",
                       description="Read OLD (a model file of any format spacp reads; an old "
                       "pickle needs --trust-pickle) and write NEW in spacp's model format.")
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--trust-pickle", action="store_true", help=_TRUST_HELP)
    p.set_defaults(func=_cmd_convert)


def _add_demo(sub):
    p = sub.add_parser("demo", help="the main job: train, predict, match, write a report",
                       description="Train SP-ACP on the first part of a route (spring or "
                       "summer to winter), predict the rest, evaluate BRIEF-Gist and SeqSLAM "
                       "(ds 4, 10, 20) with and without the prediction, and write a report "
                       "folder (plots, montages, results.json, report.html). Without --data: "
                       "the built-in route.")
    p.add_argument("--data", default=None,
                   help="a folder with one sub-folder of aligned frames per condition, or "
                   "'nordland': the real Nordland 64x32 frames of the docs' tables (frames "
                   "17-1799 of the public set, 1,783 summer/winter pairs), fetched into the "
                   "data home first if missing (as `spacp fetch nordland`; a folder named "
                   "nordland: ./nordland)")
    _data_home_options(p)
    p.add_argument("--out", default="spacp-demo", help="report folder (default: spacp-demo)")
    p.add_argument("--source", default=None, help="query condition (default: spring or the "
                   "first other than the target)")
    p.add_argument("--target", default="winter", help="database condition (default: winter)")
    p.add_argument("--train", type=_fraction_or_count, default=0.5,
                   help="training frames: a count or a fraction (default: 0.5)")
    p.add_argument("--n-frames", type=_positive, default=600,
                   help="built-in route length (default: 600)")
    p.add_argument("--size", type=_size, default=(120, 214),
                   help="built-in route WIDTHxHEIGHT (default: 214x120)")
    _translate_option(p, "the way the report recommends and judges; both are measured")
    _predictor_options(p)
    _run_options(p)
    p.set_defaults(func=_cmd_demo)


def _add_fit(sub):
    p = sub.add_parser("fit", help="train a predictor from aligned folders",
                       description="Learn SP-ACP from pixel-aligned pairs: image i of --source "
                       "and image i of --target show the same place. An interrupted run "
                       "resumes: segmentations and descriptors are cached beside the output.")
    p.add_argument("--source", required=True, help="folder of source-condition images")
    p.add_argument("--target", required=True, help="folder of target-condition images")
    p.add_argument("-o", "--output", required=True, help="model file to write (.spacp)")
    _predictor_options(p)
    p.add_argument("--cache", default=None, help="cache folder: new, empty, or an earlier "
                   "run's (default: OUTPUT.cache); after success spacp removes what it put "
                   "there, and the folder if it created it")
    p.add_argument("--keep-cache", action="store_true")
    p.add_argument("--no-dither", dest="dither", action="store_false",
                   help="the model rounds its predictions to the images' integer dtype "
                   "(spacp 0.1's predictions) instead of dithering them (the default: "
                   "AppearanceChangePredictor(dither=True)); recorded in the model file")
    _run_options(p, on_error=True)
    p.set_defaults(func=_cmd_fit)


def _add_predict(sub):
    p = sub.add_parser("predict", help="predict a folder of images with a model",
                       description="Predict every image of IN_DIR under the model's target "
                       "condition into OUT_DIR (PNG, same names; dithered to the images' "
                       "bits unless the model rounds: fitted with --no-dither or written by "
                       "spacp 0.1, as `spacp info MODEL` shows). OUT_DIR records which "
                       "model made which prediction from which input: predictions of this "
                       "model from the same inputs are kept, so an interrupted run resumes; "
                       "outputs of anything else are refused (or replaced with --overwrite).")
    p.add_argument("model")
    p.add_argument("in_dir")
    p.add_argument("out_dir")
    p.add_argument("--mass", type=_mass, default=None, metavar="M",
                   help="override the model's translation mass: wta or a number in (0, 1]")
    p.add_argument("--painting", choices=["translation", "aligned", "calibrated"], default=None,
                   help="override the model's painting (aligned and calibrated read the source "
                   "words' aligned patches, which models fitted before spacp 0.2 do not hold)")
    p.add_argument("--source-share", type=_share, default=None, metavar="S",
                   help="override the model's share of the source word's own patch (0: the "
                   "painting alone; 1: the word images)")
    p.add_argument("--neighbors", type=_neighbors, default=None, metavar="K",
                   help="override the model's soft assignment: the K nearest source words a "
                   "superpixel's painting mixes (1: the tree's descent, the paper's)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace outputs in OUT_DIR that this model did not make from these "
                   "inputs (without it, such outputs are refused)")
    p.add_argument("--trust-pickle", action="store_true", help=_TRUST_HELP)
    _run_options(p, seed=False, on_error=True)
    p.set_defaults(func=_cmd_predict)


def _add_evaluate(sub):
    p = sub.add_parser("evaluate", help="place recognition between two aligned folders",
                       description="Match --queries against --database (query i shows the "
                       "place of database image i) and report the max F-score and the recall "
                       "at 100% precision. With --model, one of them is predicted first "
                       "(--translate: the folder in the model's source condition), and both "
                       "direct baselines are reported beside it.")
    p.add_argument("--database", required=True)
    p.add_argument("--queries", required=True)
    p.add_argument("--model", default=None)
    p.add_argument("--trust-pickle", action="store_true", help=_TRUST_HELP)
    p.add_argument("--matcher", choices=["seqslam", "brief-gist", "fabmap"], default="seqslam")
    p.add_argument("--ds", type=_positive, default=10, help="SeqSLAM sequence length")
    p.add_argument("--match-window", type=_non_negative, default=None,
                   help="SeqSLAM: frames excluded around a match for the second best "
                   "(default: 10; below the database's frames - 1)")
    p.add_argument("--tolerance", type=int, default=None,
                   help="aligned folders: frames either side that show the same place "
                   "(default: 5)")
    p.add_argument("--ground-truth", default=None, metavar="FILE",
                   help="which database images show every query's place, when the folders "
                   "are not aligned: VPR-Bench's ground_truth_new.npy (read without running "
                   "code from it), a boolean (query, database) .npy matrix, VPR_Tutorial's "
                   "GT.npz (GThard, GTsoft) or a CSV of positions (image,x,y or "
                   "image,latitude,longitude, paths relative to the CSV) with --radius")
    p.add_argument("--radius", type=float, default=None,
                   help="with a CSV of positions: metres within which a database image "
                   "shows the query's place")
    p.add_argument("--soft-radius", type=float, default=None,
                   help="with a CSV of positions: pairs within it but not --radius count "
                   "neither right nor wrong")
    p.add_argument("--predictions", default=None,
                   help="folder for the predictions (default: OUT.predicted); predictions "
                   "of this model from the same inputs in it are reused")
    p.add_argument("--overwrite", action="store_true",
                   help="replace predictions in that folder that this model did not make")
    p.add_argument("--translate", choices=["database", "queries"], default="queries",
                   help="with --model: which folder holds the model's source condition and is "
                   "predicted (default: queries)")
    p.add_argument("--enhance", choices=["predicted", "database", "queries", "both"],
                   default="predicted",
                   help="SeqSLAM's contrast enhancement axis: along the predicted sequence "
                   "(default; OpenSeqSLAM's, the database, without --model), or as given")
    p.add_argument("--moving-only", action="store_true",
                   help="leave out the frames that repeat the one before in either folder "
                   "(a train standing at a station, a dark tunnel: no matcher can place "
                   "them to within the tolerance; spacp.datasets.still_frames)")
    p.add_argument("--out", default=None, help="write the results as JSON")
    _run_options(p)
    p.set_defaults(func=_cmd_evaluate)


def _add_experiment(sub):
    p = sub.add_parser("experiment", help="one of the paper's experiments",
                       description="Run an experiment of spacp.experiments on aligned frames "
                       "and write NAME.json, NAME.md and NAME.png into --out; segmentations, "
                       "descriptors and finished fits are cached in OUT/cache, so an "
                       "interrupted run resumes.")
    p.add_argument("name", choices=sorted(_EXPERIMENTS))
    p.add_argument("--data", required=True,
                   help="a folder with one sub-folder of aligned frames per condition, or "
                   "'nordland': the Nordland 64x32 frames of the docs' tables, fetched into "
                   "the data home first if missing (as for spacp demo)")
    _data_home_options(p)
    p.add_argument("--out", required=True)
    p.add_argument("--source", default=None)
    p.add_argument("--target", default="winter")
    p.add_argument("--train", type=_fraction_or_count, default=0.25)
    p.add_argument("--gap", type=int, default=0)
    p.add_argument("--translate", choices=["both", "database", "queries"], default="both",
                   help="which ways of using the prediction to report (default: both; the "
                   "direct baselines and the controls are always reported)")
    p.add_argument("--enhance", choices=["predicted", "database", "queries", "both"],
                   default="predicted", help="SeqSLAM's contrast enhancement axis (default: "
                   "along the predicted sequence)")
    _predictor_options(p)
    _run_options(p, on_error=True)
    p.set_defaults(func=_cmd_experiment)


def _add_route(sub):
    p = sub.add_parser("route", help="write the built-in route to a folder (and a montage)",
                       description="Render the built-in route: one folder of PNG frames per "
                       "condition, frame i of every condition showing place i, and montage.png.")
    p.add_argument("--out", default="spacp-route", help="output folder (default: spacp-route)")
    p.add_argument("--n-frames", type=_positive, default=200,
                   help="frames per condition (default: 200)")
    p.add_argument("--size", type=_size, default=(240, 427),
                   help="WIDTHxHEIGHT of the frames (default: 427x240)")
    p.add_argument("--conditions", nargs="+", default=["spring", "summer", "fall", "winter", "night"],
                   choices=["spring", "summer", "fall", "winter", "night"], metavar="CONDITION")
    p.add_argument("--seed", type=_seed, default=0,
                   help="random seed of the route, 0 to 4294967295 (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_route)


def _add_extract_frames(sub):
    p = sub.add_parser("extract-frames", help="extract frames from a video by timestamp",
                       description="Extract frames at a fixed rate as the paper's avconv "
                       "recipes (training/validation: --fps 2 --start 02:02:00 --duration 1800; "
                       "test: --fps 0.1). A rerun skips frames already written.")
    p.add_argument("video")
    p.add_argument("out_dir")
    p.add_argument("--fps", type=float, default=2.0)
    p.add_argument("--start", default="0", help="seconds or HH:MM:SS (default: 0)")
    p.add_argument("--duration", default=None, help="seconds or HH:MM:SS (default: the rest)")
    p.add_argument("--size", type=_size, default=(480, 854),
                   help="WIDTHxHEIGHT of the frames written (default: 854x480)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_extract)


def _open_closed_streams():
    """Started with stdout or stderr closed (``>&-``): Python makes them None, and joblib's
    workers (loky) flush stdout when they start. Such a stream goes to the null device."""
    for fd, name in ((1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is not None:
            continue
        try:
            os.fstat(fd)
        except OSError:  # closed: the null device in its place, inherited by the workers
            from ._io import point_at_null  # (only then: the command line starts light)

            with contextlib.suppress(OSError):
                point_at_null(fd)
                setattr(sys, name, open(fd, "w", closefd=False))  # noqa: SIM115 (for the process)
        else:  # open, but set to None by a caller of main(): silenced, its file left alone
            setattr(sys, name, open(os.devnull, "w"))  # noqa: SIM115 (for the process)


def main(argv=None):
    """Run the ``spacp`` command line; returns the exit code."""
    _open_closed_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe (spacp info model | head) raises here, not at exit
        return code
    except BrokenPipeError:  # the reader has gone: stop quietly, as a SIGPIPE'd tool does
        from ._io import silence_stdout

        silence_stdout()
        return 141
    except (ValueError, FileNotFoundError, TypeError, KeyError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"spacp {args.command}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file system's answer: name the path and what to do
        import errno

        where = f"{exc.filename}: " if exc.filename else ""
        what = exc.strerror or str(exc)
        if exc.errno == errno.ENAMETOOLONG:
            print(f"spacp {args.command}: error: {where}{what}: the file system does not take "
                  "a name this long; rename the file (or choose a shorter path)",
                  file=sys.stderr)
            return 2
        print(f"spacp {args.command}: error: {where}{what}; check the path, its permissions "
              "and the free space, then run the same command again (finished work is kept)",
              file=sys.stderr)
        return 2
    except MemoryError:  # (a raised SPACP_MAX_IMAGE_PIXELS, a --size the machine cannot hold)
        print(f"spacp {args.command}: error: out of memory; use smaller images (--size) or "
              "fewer of them, or leave SPACP_MAX_IMAGE_PIXELS at a size this machine holds "
              "(finished work is kept)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"spacp {args.command}: interrupted; run the same command again to resume",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
