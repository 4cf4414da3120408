"""``spacp map`` and ``spacp localise``: build a map once, localise a stream against it."""

import json
import signal
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ._io import IMAGE_SUFFIXES, printable, silence_stdout

# as in spacp.cli: each command imports the modules it runs inside its own function, so
# that the command line starts light (`spacp --help`, `spacp --version`)


def load_map(path):
    """The OnlineSeqSLAM of a map file (a saved OnlineSeqSLAM, or a fitted SeqSLAM whose
    database becomes the map); a clear error for any other file."""
    from .persistence import load
    from .place_recognition import OnlineSeqSLAM, SeqSLAM

    path = Path(path)
    if path.is_dir():
        raise ValueError(f"MAP {path} is a folder, not a map file (spacp map DATABASE -o "
                         "map.spacp writes one)")
    if not path.is_file():
        raise FileNotFoundError(f"MAP {path} not found (build one with: spacp map DATABASE "
                                f"-o {path.name})")
    with warnings.catch_warnings():  # a map that can match nothing: refused below, once
        warnings.simplefilter("ignore", UserWarning)
        try:
            obj = load(path)
        except ValueError as exc:
            raise ValueError(f"MAP {path}: {exc}") from None
        for cls in (OnlineSeqSLAM, SeqSLAM):
            if isinstance(obj, cls):
                if not hasattr(obj, "database_features_"):
                    raise ValueError(f"MAP {path} holds an unfitted {cls.__name__}: no "
                                     "database")
                try:
                    online = obj if cls is OnlineSeqSLAM else OnlineSeqSLAM.from_matcher(obj)
                except ValueError as exc:  # a SeqSLAM setting no stream can take
                    raise ValueError(f"MAP {path}: {exc}") from None
                break
        else:
            online = None
    if online is not None:
        short = online._why_no_match()
        if short:  # as spacp map refuses to write it: every frame would be "no match"
            raise ValueError(f"MAP {path} can match no stream: {short}")
        return online
    raise ValueError(f"MAP {path} holds a model of type {type(obj).__name__}, not a map (a fitted "
                     "OnlineSeqSLAM or SeqSLAM); build one with: spacp map DATABASE "
                     f"[--model {path.name}] -o map.spacp")


def stream_frames(stream):
    """(number of frames or None, iterator of (name, RGB uint8 frame)) of a folder of
    frames in order, or of a video file (read through OpenCV)."""
    stream = Path(stream)
    if stream.is_dir():
        from .datasets import load_sequence

        try:
            frames = load_sequence(stream)
        except ValueError as exc:
            raise ValueError(f"STREAM: {exc}") from None
        if len(frames) == 0:
            raise ValueError(f"STREAM {stream} holds no image: a stream of zero frames")
        return len(frames), ((name, frames[i]) for i, name in enumerate(frames.names))
    if not stream.is_file():
        raise FileNotFoundError(f"STREAM {stream} not found (a folder of frames in order, "
                                "or a video file)")
    import cv2

    capture = cv2.VideoCapture(str(stream))
    if not capture.isOpened():
        raise ValueError(f"STREAM {stream}: OpenCV cannot read it as a video (and it is not "
                         "a folder of frames)")
    ok, first = capture.read()
    if not ok:
        capture.release()
        raise ValueError(f"STREAM {stream} holds no frame: a stream of zero frames")
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) or None

    def frames():
        try:
            frame, t = first, 0
            while True:
                yield f"frame {t}", cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
                ok, frame = capture.read()
                if not ok:
                    return
                t += 1
        finally:
            capture.release()

    return count, frames()


def _line(m, names, as_json):
    query = int(m[0])
    index, score = int(m[1]), float(m[2])
    name = names.pop(query, None)
    if as_json:
        return json.dumps({"query": query, "frame": name,
                           "database": index if index >= 0 else None,
                           "score": None if np.isnan(score) else round(score, 6)})
    # a frame's name escaped: bytes that are not UTF-8 (a UTF-8 terminal cannot print
    # their surrogates, and the stream would end there), control characters (a name
    # could write a line of its own)
    where = f" ({printable(name)})" if name else ""
    if index < 0:
        return f"query {query}{where}: no match"
    return f"query {query}{where}: database frame {index}, score {score:.4f}"


def cmd_localise(args):
    try:
        return _localise(args)
    except BrokenPipeError:
        # the reader went away (`| head -2`, a closed socket): stop quietly as a Unix filter
        # does, exit 141 (128 + SIGPIPE); stdout goes to /dev/null so that the interpreter's
        # last flush at exit has nowhere to fail
        silence_stdout()
        return 141


def _localise(args):
    online = load_map(args.map)
    if args.trajectory:
        online.set_params(trajectory=args.trajectory)
    if args.n_jobs is not None:
        online.set_params(n_jobs=args.n_jobs)
    online.reset()
    count, frames = stream_frames(args.stream)
    names = {}  # query number -> frame name, until the query is decided
    seen = decided = matched = 0
    times = []
    out = sys.stdout

    def emit(result):
        nonlocal decided, matched
        for row in zip(result.query, result.index, result.score):
            print(_line(row, names, args.json), file=out, flush=True)
            decided += 1
            matched += int(row[1] >= 0)

    # Ctrl-C sets a flag that the loop reads between frames: no frame is half matched and
    # no decided query goes unprinted (a KeyboardInterrupt could fall between the two)
    stop = []
    try:
        previous = signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    except ValueError:  # not the main thread: Ctrl-C stays a KeyboardInterrupt
        previous = None
    try:
        for name, frame in frames:
            if stop:
                break
            names[seen] = name
            t = time.perf_counter()
            try:
                result = online.update(frame)
            except ValueError as exc:
                where = "" if name.startswith("frame ") else f", {name}"
                raise ValueError(f"STREAM {args.stream}{where}: {exc}") from None
            times.append(time.perf_counter() - t)
            seen += 1
            emit(result)
        if not stop:
            emit(online.finish())
    except KeyboardInterrupt:
        stop.append(True)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    interrupted = bool(stop)
    if not interrupted and count is not None and seen < count:
        print(f"spacp localise: warning: STREAM {args.stream} ended after {seen} of the "
              f"{count} frames it announces (a truncated or damaged video?)", file=sys.stderr)
    summary = {"frames": seen, "decided": decided, "matched": matched,
               "pending": seen - decided, "latency_frames": int(online.latency_),
               "median_ms_per_frame": round(1000 * float(np.median(times)), 3) if times else None,
               "database_frames": int(online.n_database_), "interrupted": interrupted}
    if args.json:
        print(json.dumps({"summary": summary}), file=out, flush=True)
    else:
        what = "interrupted" if interrupted else "localised"
        ms = summary["median_ms_per_frame"]
        print(f"{what}: {seen} frames against {online.n_database_} map frames, {decided} "
              f"decided ({matched} matched, {decided - matched} without a match), "
              f"{seen - decided} pending; latency {online.latency_} frames"
              + (f", {ms:.2f} ms a frame (median)" if ms is not None else ""),
              file=out, flush=True)
    return 130 if interrupted else 0


def _check_map_output(out):
    """Refuse an -o that would destroy or pollute something that is not a map: an image
    name (a database frame, or a file a later folder load would fail to decode), or an
    existing file that is not a spacp model file (replacing a map or a model is fine: the
    write is atomic)."""
    if out.suffix.lower() in IMAGE_SUFFIXES:  # what load_sequence reads as a frame
        raise ValueError(f"-o {out} has an image's name ({out.suffix}): a map is a model "
                         "file, choose a name such as map.spacp")
    if out.is_file() and out.stat().st_size > 0:  # an empty file holds nothing to lose
        with open(out, "rb") as fh:
            head = fh.read(4)
        if head != b"PK\x03\x04":
            raise ValueError(f"-o {out} exists and is not a spacp model file: spacp map "
                             "replaces only a map or model file; choose another path (or "
                             "remove that file yourself)")


def cmd_map(args):
    from ._io import check_not_an_input, check_writable
    from .datasets import load_sequence
    from .persistence import save
    from .place_recognition import OnlineSeqSLAM

    out = Path(args.output)
    try:
        check_writable(out)
    except ValueError as exc:
        raise ValueError(f"-o: {exc}") from None
    check_not_an_input(out, [("DATABASE", args.database), ("--model", args.model),
                             ("--predictions", args.predictions)], "-o")
    _check_map_output(out)
    try:
        database = load_sequence(args.database)
    except ValueError as exc:
        raise ValueError(f"DATABASE: {exc}") from None
    if len(database) == 0:
        raise ValueError(f"DATABASE {args.database} holds no image")
    source = "database"
    if args.model:
        from ._prediction_folder import file_sha256, predict_folder
        from .persistence import load

        model = load(args.model)
        if not hasattr(model, "predict") or not hasattr(model, "vocabulary_source_"):
            raise ValueError(f"--model {args.model} holds a model of type {type(model).__name__}, not a "
                             "fitted SP-ACP predictor (from spacp fit)")
        predicted_dir = Path(args.predictions) if args.predictions else out.with_name(
            out.name + ".predicted")
        if predicted_dir.resolve() == Path(args.database).resolve():
            raise ValueError(f"--predictions {predicted_dir} is the DATABASE folder")
        written, kept, targets = predict_folder(model, args.model, args.database,
                                                predicted_dir, n_jobs=args.n_jobs,
                                                quiet=args.quiet, overwrite=args.overwrite,
                                                only_outputs=True, label="--predictions")
        predicted = load_sequence(predicted_dir)
        position = {name: i for i, name in enumerate(predicted.names)}
        database = predicted[[position[t.name] for t in targets]]
        source = (f"{len(targets)} frames translated by {args.model} (sha256 "
                  f"{file_sha256(args.model)[:12]}; {written} predicted, {kept} kept) in "
                  f"{predicted_dir}")
    online = OnlineSeqSLAM(ds=args.ds, enhance=args.enhance, trajectory=args.trajectory,
                           match_window=args.match_window, n_jobs=args.n_jobs)
    try:
        online._validate_params()
    except ValueError as exc:  # sklearn's words name the parameter, not the option
        raise ValueError(f"--ds/--match-window/--n-jobs: {exc}") from None
    if not args.quiet:  # reading and describing every frame: the map's long step
        print(f"describing {len(database)} frames of {args.database} ...", file=sys.stderr,
              flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        try:
            online.fit(database)
        except UserWarning as exc:  # a map no stream can ever match is not written
            raise ValueError(f"--ds {args.ds}: {exc}") from None
        except ValueError as exc:
            if "match_window" in str(exc):
                raise ValueError(f"DATABASE {args.database}: {exc} (--match-window)") from None
            raise
    online.set_params(n_jobs=None)  # the map does not fix the threads of its users
    save(online, out)
    print(f"wrote {out}: a map of {online.n_database_} frames from {args.database}"
          + (f", {source}" if args.model else "")
          + f" (ds={args.ds}, enhance={args.enhance}, trajectory={args.trajectory})")
    return 0


def add_parsers(sub):
    """The two sub-commands (spacp.cli calls this)."""
    p = sub.add_parser("map", help="build a map for spacp localise (optionally translated "
                       "once by a model)",
                       description="Compute the features of a folder of database frames "
                       "once and save them as a map file for `spacp localise`. With --model "
                       "the frames are first translated by the SP-ACP model into the "
                       "condition the robot will meet (the database way), once; the "
                       "predictions are kept beside the map (a rerun reuses them).")
    p.add_argument("database", metavar="DATABASE", help="folder of the route's frames, in order")
    p.add_argument("-o", "--output", required=True, metavar="MAP", help="the map file to write")
    p.add_argument("--model", help="an SP-ACP model (spacp fit) to translate the frames once")
    p.add_argument("--predictions", metavar="DIR",
                   help="folder of the translated frames (default: MAP.predicted); "
                   "predictions of this model from the same frames in it are reused")
    p.add_argument("--overwrite", action="store_true",
                   help="with --model: replace predictions in that folder that this model "
                   "did not make (another model's, another painting's; without it, they are "
                   "refused)")
    p.add_argument("--ds", type=int, default=10, help="sequence length (default: 10)")
    p.add_argument("--enhance", choices=["database", "queries", "both"], default="database",
                   help="contrast enhancement axis (default: database, no added latency)")
    p.add_argument("--trajectory", choices=["centred", "trailing"], default="centred",
                   help="centred (OpenSeqSLAM, latency ds/2) or trailing (no latency)")
    p.add_argument("--match-window", type=int, default=10,
                   help="frames excluded around a match for the second best (default: 10; "
                   "below the database's frames - 1)")
    p.add_argument("--n-jobs", type=int, default=None)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("localise", help="localise a stream of frames against a map, frame "
                       "by frame",
                       description="Feed the frames of STREAM (a folder of frames in order, "
                       "or a video file) one at a time to the map's OnlineSeqSLAM and print "
                       "one line per query as its match is decided, then a summary. Ctrl-C "
                       "stops cleanly, with the summary of what was decided.")
    p.add_argument("map", metavar="MAP", help="a map file (spacp map), or a saved fitted SeqSLAM")
    p.add_argument("stream", metavar="STREAM", help="folder of frames in order, or a video file")
    p.add_argument("--json", action="store_true", help="JSON lines instead of text")
    p.add_argument("--trajectory", choices=["centred", "trailing"], default=None,
                   help="override the map's trajectories")
    p.add_argument("--n-jobs", type=int, default=None, help="threads for every frame")
    p.set_defaults(func=cmd_localise)
