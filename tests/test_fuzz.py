"""Random shapes, dtypes and parameter values at every public entry point (a fixed seed).

Each call either succeeds, leaving its input unchanged, or raises ValueError, TypeError,
NotFittedError or IncompatibleModelError from spacp's own checks (or scikit-learn's
parameter validation), with a message: never an error from inside numpy, numba, OpenCV or
joblib.
"""

import os
import sys
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

import spacp
from spacp import (
    AppearanceChangePredictor,
    HierarchicalVocabulary,
    SuperpixelDescriptor,
    SuperpixelSegmenter,
    TranslationDictionary,
)
from spacp.metrics import precision_recall
from spacp.persistence import IncompatibleModelError, load, save
from spacp.place_recognition import BriefGist, FabMap, OnlineSeqSLAM, SeqSLAM

ALLOWED = (ValueError, TypeError, NotFittedError, IncompatibleModelError)
SPACP_DIR = str(Path(spacp.__file__).parent)
#: scikit-learn's own checks: parameter validation and check_is_fitted
SKLEARN_CHECKS = ("sklearn/utils/_param_validation.py", "sklearn/utils/validation.py")
N_CASES = 400
#: random command lines (most are refused within milliseconds; a few succeed)
N_CLI_CASES = int(os.environ.get("SPACP_FUZZ_CLI_CASES", 120))

DTYPES = [np.uint8, np.uint16, np.int8, np.int32, np.int64, np.float16, np.float32,
          np.float64, bool, np.complex64, object, ">u2", ">f8"]
JUNK = [-1, 0, 1.5, float("nan"), float("inf"), None, "x", True, (0, 0), [3], ()]
#: plausible values of every fuzzed parameter (junk is mixed in at random)
PLAUSIBLE = {
    "n_segments": [4, 10, 30], "compactness": [0.1, 10.0], "max_iter": [1, 5],
    "backend": ["spacp", "skimage", "opencv"], "n_jobs": [None, 1, 2, -1],
    "color_bins": [0, 4, 10, None], "texture": ["usurf", "sift", None],
    "include_y": [True, False], "weights": [(1.0, 1.5, 4.0), (1, 0, 1), (1.0, 2.0)],
    "n_words": [2, 4, 9], "depth": [1, 2, 4], "patch_size": [2, 8, 16],
    "random_state": [0, 1, None], "mass": [1.0, 0.5, 1e-12, "wta"],
    "memory": [None], "image_size": [(32, 64), (16, 32), (8, 8)], "ds": [2, 4, 10],
    "vmin": [0.8, 1.0], "vmax": [1.2, 1.5], "contrast_window": [2, 10],
    "match_window": [2, 10], "chunk_size": [1, 512], "size": [57, 60, 64],
    "bytes_per_channel": [16, 32, 64], "color": ["opponent", "grey"], "n_tiles": [1, 2, 3],
    "tolerance": [0, 2, 5], "condition": ["source", "target"],
}


def _value(rng, name=None):
    if name in PLAUSIBLE and rng.random() < 0.7:
        options = PLAUSIBLE[name]
    else:
        options = JUNK
    return options[rng.integers(len(options))]


def _good_image(rng, h=None, w=None):
    h = h or int(rng.integers(12, 40))
    w = w or int(rng.integers(12, 40))
    shape = [(h, w, 3), (h, w), (h, w, 1)][rng.integers(3)]
    kind = rng.integers(3)
    base = rng.random(shape)
    if kind == 0:
        return (base * 255).astype(np.uint8)
    if kind == 1:
        return (base * 65535).astype(np.uint16)
    return base.astype(np.float32)


def _image(rng):
    """A valid image half the time; otherwise one thing wrong (shape, dtype, values)."""
    if rng.random() < 0.5:
        return _good_image(rng)
    h, w = (int(v) for v in rng.choice([0, 1, 2, 5, 16, 24, 33], size=2))
    shape = [(), (w,), (h, w), (h, w, 1), (h, w, 2), (h, w, 3), (h, w, 3), (h, w, 3),
             (h, w, 4), (2, h, w, 3)][rng.integers(10)]
    dtype = np.dtype(DTYPES[rng.integers(len(DTYPES))])
    if dtype.kind == "O":
        a = np.empty(shape, object)
        a[...] = 1
        return a
    base = rng.random(shape)
    if dtype.kind in "ui":
        a = (base * min(np.iinfo(dtype).max, 65535)).astype(dtype)
    elif dtype.kind == "b":
        a = base > 0.5
    else:
        a = base.astype(dtype)
        if a.size and dtype.kind == "f":
            a.flat[int(rng.integers(a.size))] = [np.nan, 1.5, -0.25, 1.0][rng.integers(4)]
    return a


def _images(rng, h=None, w=None):
    """A collection of images (or one), mostly valid, of one size when h, w are given."""
    choice = rng.integers(6)
    if choice == 0:
        return _image(rng)
    if choice == 1:
        return [] if rng.random() < 0.5 else "frames/"
    n = int(rng.integers(2, 5))
    h = h or int(rng.integers(12, 40))
    w = w or int(rng.integers(12, 40))
    good = [_good_image(rng, h, w) for _ in range(n)]
    if choice == 2:
        good[rng.integers(n)] = _image(rng)
    if choice == 3:
        return np.stack([(g * 0 + 1) if g.dtype == np.float32 else g for g in good
                         if g.ndim == good[0].ndim] or good[:1])
    return good


def _scores(rng):
    """A similarity matrix or one score per query, sometimes with NaN, of a random dtype."""
    shape = [(6, 9), (9,), (9,), (0, 4), (0,), (3, 4, 2)][rng.integers(6)]
    dtype = [np.float64, np.float64, np.float32, np.int64, np.complex128, bool,
             object][rng.integers(7)]
    a = rng.random(shape)
    if a.size and rng.random() < 0.5 and dtype in (np.float64, np.float32):
        a.flat[0] = np.nan
    return a.astype(dtype)


def _descriptors(rng, d=None):
    """A descriptor matrix: mostly valid, sometimes of the wrong width, dtype or values."""
    n, d = int(rng.integers(0, 60)), d or int(rng.integers(1, 8))
    D = rng.random((n, d))
    r = rng.random()
    if r < 0.1 and D.size:
        D.flat[0] = np.nan
    elif r < 0.2:
        D = D * 1e30
    elif r < 0.3:
        D = D.astype(np.complex64)
    elif r < 0.4:
        D = D[:, 0]
    return D


def _snapshot(obj):
    if isinstance(obj, np.ndarray):
        return ("array", obj.dtype, obj.shape, obj.tobytes() if obj.dtype != object else
                repr(obj.tolist()))
    if isinstance(obj, (list, tuple)):
        return (type(obj).__name__, tuple(_snapshot(o) for o in obj))
    return ("other", repr(obj))


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    rng = np.random.default_rng(0)
    X = [(rng.random((24, 33, 3)) * 255).astype(np.uint8) for _ in range(3)]
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=12, vocabulary__n_words=8)
    acp.fit(X, [255 - x for x in X])
    frames = [(rng.random((32, 64)) * 255).astype(np.uint8) for _ in range(14)]
    model = tmp_path_factory.mktemp("fuzz") / "m.spacp"
    save(acp, model)
    seg = SuperpixelSegmenter(n_segments=12).transform(X[0])
    return {"acp": acp, "X": X, "frames": frames, "model": model, "seg": seg,
            "seqslam": SeqSLAM(ds=4).fit(frames), "brief": BriefGist().fit(frames[:4]),
            "fabmap": FabMap(n_words=16, random_state=0).fit(X)}


def _entry_points(f, tmp):
    """(name, call(rng) -> (function, args)) for every public entry point."""
    acp, X = f["acp"], f["X"]

    def with_params(est, names, rng):
        est = clone(est)
        for name in names:
            if rng.random() < 0.5:
                est.set_params(**{name: _value(rng, name.split("__")[-1])})
        return est

    def corrupt_model(rng):
        path = tmp / f"bad{rng.integers(1 << 30)}.spacp"
        data = f["model"].read_bytes()
        cut = int(rng.integers(0, len(data)))
        path.write_bytes(data[:cut] if rng.random() < 0.5 else
                         data[:cut] + bytes(rng.integers(0, 256, 64, dtype=np.uint8)))
        return load, (path,)

    return [
        ("segmenter.transform", lambda r: (with_params(
            SuperpixelSegmenter(n_segments=10), ["n_segments", "compactness", "max_iter",
                                                 "backend", "n_jobs"], r).transform,
            (_images(r),))),
        ("descriptor.transform", lambda r: (with_params(
            SuperpixelDescriptor(), ["color_bins", "texture", "include_y", "weights"],
            r).transform, ([f["seg"], f["seg"], _value(r)][r.integers(3)],))),
        ("vocabulary.fit", lambda r: (with_params(
            HierarchicalVocabulary(n_words=4, depth=2), ["n_words", "depth", "max_iter",
                                                         "patch_size", "random_state"],
            r).fit, (_descriptors(r),))),
        ("vocabulary.predict", lambda r: (acp.vocabulary_source_.predict,
                                          (_descriptors(r, [159, 159, 4][r.integers(3)]),))),
        ("dictionary.translate", lambda r: (acp.dictionary_.translate, (
            [r.integers(-1, 10, 4), r.random(3) * 5, np.arange(3.0), [[1, 2]]][r.integers(4)],
            _value(r, "mass")))),
        ("dictionary.fit", lambda r: (TranslationDictionary().fit, (_images(r), _images(r)))),
        ("predictor.fit", lambda r: (with_params(
            AppearanceChangePredictor(random_state=0).set_params(
                segmenter__n_segments=8, vocabulary__n_words=4),
            ["segmenter__n_segments", "vocabulary__n_words", "dictionary__mass", "n_jobs",
             "memory", "vocabulary__patch_size", "vocabulary__depth"], r).fit,
            (_images(r, 20, 30), _images(r, 20, 30)))),
        ("predictor.predict", lambda r: (acp.predict, (_images(r),))),
        ("predictor.word_images", lambda r: (acp.word_images,
                                             (_images(r), _value(r, "condition")))),
        ("predictor.score", lambda r: (acp.score, (_images(r, 24, 33), _images(r, 24, 33)))),
        ("predictor.predict(mass)", lambda r: (clone(acp).set_params(
            dictionary__mass=_value(r, "mass")).fit(X, X).predict, (X[0],))),
        ("seqslam.fit", lambda r: (with_params(
            SeqSLAM(ds=4), ["image_size", "patch_size", "ds", "vmin", "vmax",
                            "contrast_window", "match_window", "chunk_size", "n_jobs"],
            r).fit, (_images(r),))),
        ("seqslam.predict", lambda r: (with_params(
            f["seqslam"], [], r).fit(f["frames"]).set_params(
                **{k: _value(r, k) for k in ["ds", "match_window", "image_size"][:r.integers(4)]}
        ).predict, ([f["frames"], _images(r, 32, 64)][r.integers(2)],))),
        ("seqslam.match", lambda r: (f["seqslam"].match, (
            [f["seqslam"].database_features_, _image(r), _descriptors(r, 2048)][r.integers(3)],))),
        ("online.update", lambda r: (OnlineSeqSLAM(ds=4).fit(f["frames"]).update,
                                     ([_image(r), f["frames"][0]][r.integers(2)],))),
        ("online.update_many", lambda r: (OnlineSeqSLAM(ds=4).fit(f["frames"]).update_many,
                                          ([_images(r), f["frames"], _image(r)][r.integers(3)],))),
        ("brief_gist.fit", lambda r: (with_params(
            BriefGist(), ["size", "n_tiles", "bytes_per_channel", "color"], r).fit,
            (_images(r),))),
        ("brief_gist.predict", lambda r: (f["brief"].predict, (_images(r),))),
        ("brief_gist.match", lambda r: (f["brief"].match, (
            [f["brief"].database_features_, _image(r)][r.integers(2)],))),
        ("fabmap.match", lambda r: (f["fabmap"].match, (
            [f["fabmap"].database_features_, _image(r)][r.integers(2)],))),
        ("precision_recall", lambda r: (
            lambda s, i, t: precision_recall(s, i, tolerance=t),
            (_scores(r),
             None if r.random() < 0.5 else r.integers(-2, 12, [9, 6, 4][r.integers(3)]),
             _value(r, "tolerance")))),
        ("load", corrupt_model),
    ]


def _raised_by_spacp(exc):
    frames = traceback.extract_tb(exc.__traceback__)
    last = frames[-1].filename if frames else ""
    return last.startswith(SPACP_DIR) or any(last.endswith(s) for s in SKLEARN_CHECKS)


def test_every_entry_point_fails_cleanly_or_succeeds(fitted, tmp_path):
    rng = np.random.default_rng(2026)
    entries = _entry_points(fitted, tmp_path)
    failures, outcomes = [], {"ok": 0, "refused": 0}
    for case in range(N_CASES):
        name, make = entries[case % len(entries)]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # NaN cast to int while building a case
                function, args = make(rng)
        except ALLOWED:
            continue  # building the case (a bad parameter at fit) already refused it
        before = [_snapshot(a) for a in args]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                warnings.simplefilter("error", RuntimeWarning)  # numpy's nonsense: a failure
                function(*args)
            outcomes["ok"] += 1
        except ALLOWED as exc:
            outcomes["refused"] += 1
            if not str(exc) or not _raised_by_spacp(exc):
                where = traceback.extract_tb(exc.__traceback__)[-1]
                failures.append(f"case {case} {name}: {type(exc).__name__} from "
                                f"{where.filename}:{where.lineno}: {str(exc)[:300]}")
        except Exception as exc:
            where = traceback.extract_tb(exc.__traceback__)[-1]
            failures.append(f"case {case} {name}: {type(exc).__name__} from "
                            f"{where.filename}:{where.lineno}: {str(exc)[:300]}")
        after = [_snapshot(a) for a in args]
        if before != after:
            failures.append(f"case {case} {name}: modified its input")
    assert not failures, "\n".join(failures[:40]) + f"\n({len(failures)} in all)"
    # the fuzzer reaches both outcomes at every entry (not only refusals)
    assert outcomes["ok"] > 100 and outcomes["refused"] > 100, outcomes


# ------------------------------------------------------------------ image files
def _valid_image_files():
    """Small valid PNG and JPEG files: grey, RGB, RGBA and 16-bit."""
    import cv2

    rng = np.random.default_rng(7)
    rgb = (rng.random((12, 17, 3)) * 255).astype(np.uint8)
    files = [(".png", rgb), (".png", rgb[:, :, 0]), (".png", np.dstack([rgb, rgb[:, :, :1]])),
             (".png", (rng.random((9, 11)) * 65535).astype(np.uint16)), (".jpg", rgb),
             (".jpg", rgb[:, :, 0])]
    return [(ext, cv2.imencode(ext, im)[1].tobytes()) for ext, im in files]


def _declare_size(data, width, height):
    """``data`` with the width and height of its header replaced (PNG IHDR, JPEG SOF)."""
    import struct

    data = bytearray(data)
    if data.startswith(b"\x89PNG"):
        data[16:24] = struct.pack(">II", width & 0xFFFFFFFF, height & 0xFFFFFFFF)
    else:
        sof = max(data.find(b"\xff\xc0"), data.find(b"\xff\xc2"))
        if sof > 0:
            data[sof + 5:sof + 9] = struct.pack(">HH", min(height, 65535), min(width, 65535))
    return bytes(data)


def _mutate(rng, data):
    choice = rng.integers(5)
    data = bytearray(data)
    if choice == 0:  # a few random bytes anywhere
        for pos in rng.integers(0, len(data), int(rng.integers(1, 8))):
            data[pos] = int(rng.integers(256))
    elif choice == 1:  # truncated
        data = data[:int(rng.integers(0, len(data)))]
    elif choice == 2:  # random junk appended or inserted
        pos = int(rng.integers(0, len(data)))
        data[pos:pos] = bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
    else:  # a declared size up to 2^31 (log-uniform), maybe with a byte flipped as well
        w, h = (int(np.exp(rng.uniform(0, np.log(2**31)))) for _ in range(2))
        data = bytearray(_declare_size(bytes(data), w, h))
        if choice == 4:
            data[int(rng.integers(0, len(data)))] ^= 0xFF
    return bytes(data)


def test_mutated_image_files_decode_or_fail_naming_the_file(tmp_path):
    """Random byte mutations of valid PNG and JPEG files, declared sizes up to 2^31: every
    file decodes to a uint8 RGB image or raises ImageReadError naming it (never a
    traceback from OpenCV, never a huge allocation: the header is read first)."""
    from spacp._io import ImageReadError, decode_image

    rng = np.random.default_rng(21)
    valid = _valid_image_files()
    failures, outcomes = [], {"ok": 0, "refused": 0}
    for case in range(240):
        ext, data = valid[case % len(valid)]
        path = tmp_path / f"case{case}{ext}"
        path.write_bytes(_mutate(rng, data))
        try:
            image, _ = decode_image(path)
            assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
            outcomes["ok"] += 1
        except ImageReadError as exc:
            outcomes["refused"] += 1
            if str(path) not in str(exc):
                failures.append(f"case {case}: the error does not name the file: {exc}")
        except Exception as exc:
            failures.append(f"case {case}: {type(exc).__name__}: {str(exc)[:200]}")
        path.unlink()
    assert not failures, "\n".join(failures[:20])
    assert outcomes["ok"] > 20 and outcomes["refused"] > 60, outcomes


# ------------------------------------------------------------------ the command line
@pytest.fixture(scope="module")
def cli_files(tmp_path_factory, fitted):
    """What random command lines point at: a tiny route, a model, a video, junk."""
    import cv2

    from spacp._io import write_image
    from spacp.datasets import make_route

    root = tmp_path_factory.mktemp("cli")
    route = make_route(n_frames=6, image_size=(24, 32), conditions=("summer", "winter"),
                       random_state=0)
    for c in route.conditions:
        for i, im in enumerate(route[c]):
            write_image(root / "route" / c / f"{i:03d}.png", im)
    (root / "empty").mkdir()
    (root / "text.txt").write_text("not an image")
    (root / "notes").mkdir()
    (root / "notes" / "a.png").write_bytes(b"not a png")
    writer = cv2.VideoWriter(str(root / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 5, (32, 24))
    for i in range(10):
        writer.write(np.full((24, 32, 3), 20 * i, np.uint8))
    writer.release()
    return {"root": root, "model": fitted["model"]}


_JUNK_ARGS = ["", "-1", "0", "nan", "inf", "-inf", "1e400", "x", "1x", "0x0", "99999999999999999999",
              "--", "-", "é", "a" * 300, "1.5", "3x2"]


def _cli_argv(rng, files, out):
    """A random argument vector: a command (or junk), its options with plausible or junk
    values, paths that exist, are missing, are files or folders of the wrong kind."""
    root = files["root"]
    paths = [root / "route" / "summer", root / "route" / "winter", root / "route", root / "empty",
             root / "text.txt", root / "notes", root / "missing", files["model"], root / "v.avi"]

    def path():
        return str(paths[rng.integers(len(paths))]) if rng.random() < 0.8 else \
            _JUNK_ARGS[rng.integers(len(_JUNK_ARGS))]

    def pick(options):
        if rng.random() < 0.9:
            return str(options[rng.integers(len(options))])
        return _JUNK_ARGS[rng.integers(len(_JUNK_ARGS))]

    small = {"--size": ["32x24", "48x32", "24x32", "8x8", "100000x100000"],
             "--n-frames": [4, 6, 8], "--seed": [0, 1, -1], "--n-jobs": [1, -1, 0, None],
             "--train": [0.5, 3, 0.25, 7, 0], "--gap": [0, 1, -1], "--ds": [2, 4, 10],
             "--tolerance": [0, 2, -1], "--fps": [1, 2, 0.5, 0, 1e6],
             "--start": ["0", "1", "00:00:01", "99"], "--duration": ["1", "2", "0"],
             "--mass": ["wta", "0.5", "1", "2", "0"], "--n-words": [4, 8, 0],
             "--n-superpixels": [8, 12, 0], "--source": ["summer", "winter", "autumn"],
             "--target": ["winter", "summer"], "--translate": ["database", "queries", "both"],
             "--matcher": ["seqslam", "brief-gist", "fabmap"], "--on-error": ["raise", "skip"],
             "--enhance": ["predicted", "database", "both"],
             "--conditions": ["summer", "winter", "night"]}
    flags = {"predict": ["--overwrite", "--trust-pickle"],
             "evaluate": ["--overwrite", "--moving-only", "--trust-pickle"],
             "fit": ["--keep-cache"], "convert": ["--trust-pickle"]}
    commands = {
        "route": ([], ["--out", "--n-frames", "--size", "--conditions", "--seed"]),
        "extract-frames": (["video", "out"], ["--fps", "--start", "--duration", "--size"]),
        "predict": (["model", "in", "out"], ["--mass", "--n-jobs", "--on-error"]),
        "evaluate": ([], ["--database", "--queries", "--model", "--matcher", "--ds",
                          "--tolerance", "--translate", "--enhance", "--out", "--predictions"]),
        "fit": ([], ["--source", "--target", "-o", "--n-words", "--n-superpixels", "--mass",
                     "--cache", "--on-error"]),
        "experiment": (["name"], ["--data", "--out", "--train", "--gap", "--source", "--target",
                                  "--translate"]),
        "demo": ([], ["--data", "--out", "--train", "--n-frames", "--size", "--source",
                      "--target"]),
        "info": (["model"], []),
        "convert": (["model", "out"], []),
    }
    # (spacp fetch downloads: its failures are tested against a local server in test_fetch)
    if rng.random() < 0.04:
        return [_JUNK_ARGS[rng.integers(len(_JUNK_ARGS))]]
    name = list(commands)[rng.integers(len(commands))]
    positional, options = commands[name]
    argv = [name]
    for kind in positional:
        if rng.random() < 0.1:
            continue  # a missing argument
        if kind == "out":
            argv.append(str(out))
        elif kind == "model":
            argv.append(str(files["model"]) if rng.random() < 0.6 else path())
        elif kind == "name":
            argv.append(pick(["season-pairs", "brief-gist-variants", "nope"]))
        else:
            argv.append(path())
    required = {"--database", "--queries", "--source", "--target", "-o", "--data", "--out"}
    for option in options:
        if rng.random() < (0.08 if option in required and name != "demo" else 0.5):
            continue
        if option in ("--out", "-o", "--cache", "--predictions"):
            argv += [option, str(out / option.strip("-")) if rng.random() < 0.7 else path()]
        elif option in ("--database", "--queries", "--model", "--data") or (option in (
                "--source", "--target") and name == "fit"):
            argv += [option, path() if option != "--model" else str(files["model"])]
        else:
            argv += [option, pick(small[option])]
    # the heavy commands need a small workload to succeed within seconds
    if name == "demo":
        argv += ["--n-frames", "8", "--size", "32x24"]
    if name == "route":
        argv += ["--n-frames", pick([2, 3]), "--size", "32x24"]
    argv += [f for f in flags.get(name, []) if rng.random() < 0.3]
    if rng.random() < 0.03:
        argv.append("--bogus")
    return argv + (["--quiet"] if name not in ("info", "convert") else [])


def test_random_command_lines_exit_0_or_2_with_a_one_line_error(cli_files, tmp_path,
                                                                monkeypatch):
    """Random argument vectors for every command: each exits 0, or 2 with one line that
    says what is wrong (argparse's usage lines may come before it), never a traceback."""
    import contextlib
    import io

    from spacp.cli import main

    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(int(os.environ.get("SPACP_FUZZ_SEED", 2121)))
    failures, codes = [], {}
    for case in range(N_CLI_CASES):
        out = tmp_path / f"out{case}"
        argv = _cli_argv(rng, cli_files, out)
        if os.environ.get("SPACP_FUZZ_VERBOSE"):
            print(argv, file=sys.__stderr__)
        stdout, stderr = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr), \
                    warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    code = main(argv)
                except SystemExit as exc:  # argparse: --help, --version, usage errors
                    code = exc.code
        except Exception as exc:
            failures.append(f"{argv}: {type(exc).__name__}: {str(exc)[:200]}")
            continue
        codes[code] = codes.get(code, 0) + 1
        err = stderr.getvalue()
        lines = [line for line in err.splitlines() if line.strip()]
        if code not in (0, 2):
            failures.append(f"{argv}: exit {code}: {err[-300:]}")
        elif "Traceback" in err:
            failures.append(f"{argv}: a traceback: {err[-300:]}")
        elif code == 2:
            errors = [line for line in lines if ": error: " in line]
            if len(errors) != 1 or lines[-1] != errors[0]:
                failures.append(f"{argv}: not one closing error line: {err[-300:]!r}")
            elif os.environ.get("SPACP_FUZZ_VERBOSE"):
                print("   ", errors[0][:160], file=sys.__stderr__)
    assert not failures, "\n".join(failures[:20]) + f"\n({len(failures)} in all)"
    assert codes.get(0, 0) >= 3 and codes.get(2, 0) >= 30, codes
