"""Issue 21, "nothing lost, second round": resumes that vouched for another model's images,
folders shared by two runs, reruns that kept files of other settings, forged cache marks,
inputs that exhaust memory, errors that came after the work. Each reproducer, with the
behaviour chosen (docs/cli.md describes it for users)."""

import json
import os
import signal
import struct
import subprocess
import sys
import time
import zlib

import cv2
import numpy as np
import pytest

from spacp import load
from spacp._io import ImageReadError, decode_image, write_image
from spacp.cli import main
from spacp.datasets import load_sequence, make_route


def _spacp(*args):
    return [sys.executable, "-m", "spacp", *map(str, args)]


@pytest.fixture(scope="module")
def route(tmp_path_factory):
    """The issue's setup: 12 frames of 48x32, summer and winter."""
    root = tmp_path_factory.mktemp("route")
    assert main(["route", "--out", str(root), "--n-frames", "12", "--size", "48x32",
                 "--conditions", "summer", "winter", "--quiet"]) == 0
    return root


@pytest.fixture(scope="module")
def models(route, tmp_path_factory):
    """Model A and model B (another mass and seed) of the issue."""
    root = tmp_path_factory.mktemp("models")
    common = ["fit", "--source", str(route / "summer"), "--target", str(route / "winter"),
              "--n-words", "8", "--n-superpixels", "20", "--quiet"]
    a, b = root / "m.spacp", root / "m2.spacp"
    assert main(common + ["-o", str(a)]) == 0
    assert main(common + ["-o", str(b), "--mass", "wta", "--seed", "5"]) == 0
    return a, b


@pytest.fixture(scope="module")
def long_source(tmp_path_factory):
    """48 frames: three batches of a prediction run."""
    root = tmp_path_factory.mktemp("long")
    frames = make_route(n_frames=48, image_size=(32, 48), conditions=("summer",),
                        random_state=3)["summer"]
    for i, im in enumerate(frames):
        write_image(root / f"{i:05d}.png", im)
    return root


def _reference(model, src, mass=None):
    """Every prediction of ``model`` from ``src``, computed in this process."""
    m = load(model)
    if mass is not None:
        m.set_params(dictionary__mass=mass)
    seq = load_sequence(src)
    return {f"{os.path.splitext(n)[0]}.png": p for n, p in zip(seq.names, m.predict(list(seq)))}


def _assert_outputs(out, reference):
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == sorted(reference)
    for name, expected in reference.items():
        np.testing.assert_array_equal(decode_image(out / name)[0], expected, err_msg=name)


class _Interrupt:
    """Makes the k-th image write of a prediction run raise KeyboardInterrupt (a Ctrl-C
    between two images), as ``timeout -s INT`` did in the issue."""

    def __init__(self, monkeypatch, k):
        import spacp._prediction_folder as pf

        name = "write_image_hashed" if hasattr(pf, "write_image_hashed") else "write_image"
        self.n, self.k, real = 0, k, getattr(pf, name)

        def write(path, image):
            if self.n == self.k:
                raise KeyboardInterrupt
            self.n += 1
            return real(path, image)

        monkeypatch.setattr(pf, name, write)
        self.undo = lambda: monkeypatch.setattr(pf, name, real)


# ------------------------------------------------ 1. a resumed --overwrite run
@pytest.mark.parametrize("k", [0, 5, 11])
def test_resumed_overwrite_run_keeps_none_of_the_other_models_images(route, models, tmp_path,
                                                                     monkeypatch, capsys, k):
    a, b = models
    out = tmp_path / "p3"
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 0
    stop = _Interrupt(monkeypatch, k)
    assert main(["predict", str(b), str(route / "summer"), str(out), "--overwrite",
                 "--quiet"]) == 130
    stop.undo()
    capsys.readouterr()
    assert main(["predict", str(b), str(route / "summer"), str(out), "--overwrite",
                 "--quiet"]) == 0
    assert f"predicted {12 - k} images" in capsys.readouterr().out
    _assert_outputs(out, _reference(b, route / "summer"))
    # and without --overwrite the resume is the same: B's unfinished batch is B's to redo
    out2 = tmp_path / "p4"
    assert main(["predict", str(a), str(route / "summer"), str(out2), "--quiet"]) == 0
    stop = _Interrupt(monkeypatch, k)
    assert main(["predict", str(b), str(route / "summer"), str(out2), "--overwrite",
                 "--quiet"]) == 130
    stop.undo()
    assert main(["predict", str(b), str(route / "summer"), str(out2), "--quiet"]) == 0
    _assert_outputs(out2, _reference(b, route / "summer"))


def test_resumed_overwrite_after_a_changed_mass(route, models, tmp_path, monkeypatch):
    a, _ = models
    out = tmp_path / "p"
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 0
    stop = _Interrupt(monkeypatch, 4)
    args = ["predict", str(a), str(route / "summer"), str(out), "--mass", "wta", "--overwrite",
            "--quiet"]
    assert main(args) == 130
    stop.undo()
    assert main(args) == 0
    _assert_outputs(out, _reference(a, route / "summer", mass="wta"))


def test_resumed_overwrite_after_an_edited_input(route, models, tmp_path, monkeypatch):
    a, _ = models
    src, out = tmp_path / "src", tmp_path / "p"
    src.mkdir()
    for p in (route / "summer").glob("*.png"):
        (src / p.name).write_bytes(p.read_bytes())
    assert main(["predict", str(a), str(src), str(out), "--quiet"]) == 0
    edited = decode_image(src / "00003.png")[0][::-1].copy()  # another picture
    write_image(src / "00003.png", edited)
    stop = _Interrupt(monkeypatch, 0)
    assert main(["predict", str(a), str(src), str(out), "--overwrite", "--quiet"]) == 130
    stop.undo()
    assert main(["predict", str(a), str(src), str(out), "--overwrite", "--quiet"]) == 0
    _assert_outputs(out, _reference(a, src))


def test_resumed_evaluate_overwrite_scores_the_new_models_images(route, models, tmp_path,
                                                                 monkeypatch):
    a, b = models
    res = tmp_path / "e.json"
    common = ["evaluate", "--database", str(route / "winter"), "--queries",
              str(route / "summer"), "--matcher", "brief-gist", "--out", str(res), "--quiet"]
    assert main(common + ["--model", str(a)]) == 0
    stop = _Interrupt(monkeypatch, 6)
    assert main(common + ["--model", str(b), "--overwrite"]) == 130
    stop.undo()
    assert main(common + ["--model", str(b), "--overwrite"]) == 0
    _assert_outputs(tmp_path / "e.json.predicted", _reference(b, route / "summer"))


def test_an_output_changed_after_it_was_written_is_not_vouched_for(route, models, tmp_path,
                                                                   capsys):
    a, _ = models
    out = tmp_path / "p"
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 0
    write_image(out / "00002.png", np.zeros((32, 48, 3), np.uint8))  # somebody's edit
    capsys.readouterr()
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 2
    assert "00002.png" in capsys.readouterr().err
    assert not decode_image(out / "00002.png")[0].any()  # refused, not replaced
    assert main(["predict", str(a), str(route / "summer"), str(out), "--overwrite",
                 "--quiet"]) == 0
    _assert_outputs(out, _reference(a, route / "summer"))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_overwrite_run_killed_at_a_random_point_resumes_to_the_new_models_outputs(
        long_source, models, tmp_path, seed):
    """Done when: kill an --overwrite run at random points (SIGKILL: no clean-up at all),
    resume, and every output is the new model's (recomputed here)."""
    a, b = models
    out = tmp_path / "p"
    assert main(["predict", str(a), str(long_source), str(out), "--quiet"]) == 0
    manifest = out / ".spacp-predictions.json"
    before = manifest.read_bytes()
    rng = np.random.default_rng(seed)
    proc = subprocess.Popen(_spacp("predict", b, long_source, out, "--overwrite", "--quiet"))
    # wait until the run has started writing (its manifest changes), then a random delay
    deadline = time.monotonic() + 120
    while proc.poll() is None and manifest.read_bytes() == before and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(float(rng.uniform(0, 1.5)))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert main(["predict", str(b), str(long_source), str(out), "--overwrite", "--quiet"]) == 0
    _assert_outputs(out, _reference(b, long_source))
    assert [p.name for p in out.glob(".*")] == [".spacp-predictions.json"]


# ------------------------------------------------ 2. two runs into one folder
def test_two_predict_processes_into_one_folder_exactly_one_proceeds(long_source, models,
                                                                    tmp_path, capsys):
    a, b = models
    out = tmp_path / "pc"
    proc = subprocess.Popen(_spacp("predict", b, long_source, out, "--quiet"))
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and not (
            (out / ".spacp-lock").exists() or (out / ".spacp-predictions.json").exists()):
        time.sleep(0.005)
    assert proc.poll() is None, "the first run ended before the second could start"
    code = main(["predict", str(a), str(long_source), str(out), "--quiet"])
    first_still_running = proc.poll() is None
    assert proc.wait() == 0
    assert first_still_running
    assert code == 2
    assert "in use by another spacp run" in capsys.readouterr().err
    # the folder is consistent: B's manifest, B's images, and B resumes over all of them
    from spacp._prediction_folder import file_sha256

    assert json.loads((out / ".spacp-predictions.json").read_text())["model"] == file_sha256(b)
    _assert_outputs(out, _reference(b, long_source))
    assert main(["predict", str(b), str(long_source), str(out), "--quiet"]) == 0
    assert "predicted 0 images" in capsys.readouterr().out
    assert not (out / ".spacp-lock").exists()


def test_a_held_folder_is_refused_and_its_temporaries_are_left(route, models, tmp_path,
                                                               capsys):
    from spacp._io import folder_lock

    a, _ = models
    out = tmp_path / "p"
    with folder_lock(out, "OUT_DIR"):
        tmp = out / ".spacp-tmp-abcd1234-00000.png.tmp"  # the other run's, being written
        tmp.write_bytes(b"half")
        assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 2
        assert "in use" in capsys.readouterr().err
        assert tmp.read_bytes() == b"half"
        assert not list(out.glob("*.png"))
    # the lock is released with the run: the next one proceeds (and removes the stale file)
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 0
    assert not tmp.exists()


def test_the_lock_of_a_killed_run_does_not_block_the_next(route, models, tmp_path):
    a, _ = models
    out = tmp_path / "p"
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; from spacp._io import folder_lock\n"
                               f"with folder_lock({str(out)!r}):\n"
                               "    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 2
    holder.kill()
    holder.wait()
    assert main(["predict", str(a), str(route / "summer"), str(out), "--quiet"]) == 0


# ------------------------------------------------ 3, 4. extract-frames and route reruns
def _video(path, fps, n, size=(32, 24)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(n):
        writer.write(np.full((size[1], size[0], 3), 8 * i, np.uint8))
    writer.release()
    return path


def _grey(path):
    return int(round(decode_image(path)[0].mean() / 8))


@pytest.mark.parametrize("video_fps, fps, expected", [(1, 2, 39), (10, 12, 24)])
def test_extract_frames_above_the_videos_rate_repeats_frames(tmp_path, capsys, video_fps, fps,
                                                             expected):
    video = _video(tmp_path / "v.avi", video_fps, 20)
    out = tmp_path / "f"
    for _ in range(2):  # the same count on a rerun
        assert main(["extract-frames", str(video), str(out), "--fps", str(fps), "--size",
                     "32x24", "--quiet"]) == 0
        assert f"{expected} frames" in capsys.readouterr().out
    files = sorted(out.glob("*.png"))
    assert len(files) == expected
    # output frame k is the source frame nearest to k / fps (repeated where two round to one)
    got = [_grey(f) for f in files]
    assert got == [int(np.floor(k / fps * video_fps + 0.5)) for k in range(expected)]


def test_extract_frames_rerun_with_other_settings_redoes_its_frames(tmp_path, capsys):
    video = _video(tmp_path / "v.avi", 10, 30)
    out = tmp_path / "k"
    assert main(["extract-frames", str(video), str(out), "--fps", "2", "--duration", "1",
                 "--size", "32x24", "--quiet"]) == 0
    assert main(["extract-frames", str(video), str(out), "--fps", "2", "--start", "1",
                 "--size", "64x48", "--quiet"]) == 0
    assert "4 frames in" in capsys.readouterr().out
    files = sorted(out.glob("*.png"))
    assert len(files) == 4
    assert all(decode_image(f)[0].shape == (48, 64, 3) for f in files)
    assert [_grey(f) for f in files] == [10, 15, 20, 25]  # the new times
    # a shorter extraction with other settings removes the earlier one's other frames
    assert main(["extract-frames", str(video), str(out), "--fps", "1", "--duration", "2",
                 "--size", "32x24", "--quiet"]) == 0
    assert len(list(out.glob("*.png"))) == 2
    # a file spacp did not make is refused, not replaced
    (out / "image-00001.png").write_bytes((out / "image-00002.png").read_bytes())
    assert main(["extract-frames", str(video), str(out), "--fps", "1", "--duration", "2",
                 "--size", "32x24", "--quiet"]) == 2
    assert "image-00001.png is in the way" in capsys.readouterr().err


def test_route_rerun_with_other_settings_replaces_its_frames_and_refuses_the_users(tmp_path,
                                                                                   capsys):
    out = tmp_path / "rr"
    base = ["route", "--out", str(out), "--conditions", "summer", "--quiet"]
    assert main(base + ["--n-frames", "4", "--size", "48x32"]) == 0
    assert main(base + ["--n-frames", "4", "--size", "48x32"]) == 0
    assert "0 frames written" not in capsys.readouterr().out
    assert main(base + ["--n-frames", "3", "--size", "64x40", "--seed", "3"]) == 0
    expected = make_route(n_frames=3, image_size=(40, 64), conditions=("summer",),
                          random_state=3)["summer"]
    files = sorted((out / "summer").glob("*.png"))
    assert len(files) == 3
    for f, im in zip(files, expected):
        np.testing.assert_array_equal(decode_image(f)[0], im)
    # a user's file in the way: refused, kept
    mine = np.full((40, 64, 3), 7, np.uint8)
    write_image(out / "summer" / "00001.png", mine)
    capsys.readouterr()
    assert main(base + ["--n-frames", "3", "--size", "64x40"]) == 2
    assert "00001.png is in the way" in capsys.readouterr().err
    np.testing.assert_array_equal(decode_image(out / "summer" / "00001.png")[0], mine)


# ------------------------------------------------ 5. forged and copied cache marks
def test_a_forged_cache_mark_deletes_nothing(route, tmp_path, capsys):
    victim = tmp_path / "victim"
    (victim / "joblib" / "src").mkdir(parents=True)
    (victim / "joblib" / "src" / "important.py").write_text("x = 1")
    (victim / ".spacp-cache.json").write_text('{"spacp_cache": true, "created": true}')
    assert main(["fit", "--source", str(route / "summer"), "--target", str(route / "winter"),
                 "-o", str(tmp_path / "m.spacp"), "--n-words", "8", "--n-superpixels", "20",
                 "--cache", str(victim), "--quiet"]) == 2
    assert "did not write for this folder" in capsys.readouterr().err
    assert (victim / "joblib" / "src" / "important.py").read_text() == "x = 1"
    from spacp._io import release_cache_folder

    release_cache_folder(victim)  # nothing proves it spacp's: nothing removed
    assert (victim / "joblib" / "src" / "important.py").read_text() == "x = 1"


def test_a_cache_mark_copied_from_spacps_own_cache_proves_nothing(tmp_path):
    from spacp._io import CACHE_MARK, claim_cache_folder, release_cache_folder

    cache = claim_cache_folder(tmp_path / "c")
    victim = tmp_path / "victim"
    (victim / "joblib").mkdir(parents=True)
    (victim / "joblib" / "mine.txt").write_text("keep")
    (victim / CACHE_MARK).write_bytes((cache / CACHE_MARK).read_bytes())
    with pytest.raises(ValueError, match="did not write for this folder"):
        claim_cache_folder(victim)
    release_cache_folder(victim)
    assert (victim / "joblib" / "mine.txt").read_text() == "keep"
    release_cache_folder(cache)  # its own: removed (spacp created it)
    assert not cache.exists()


# ------------------------------------------------ 6. decompression bombs
def _png_declaring(width, height):
    def chunk(kind, body):
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2,
                                                              0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))


def _jpeg_declaring(width, height):
    _ok, buf = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))
    data = bytearray(buf.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.mark.parametrize("make", [_png_declaring, _jpeg_declaring])
def test_a_file_declaring_a_huge_image_is_refused_before_decoding(tmp_path, make):
    path = tmp_path / ("bomb.png" if make is _png_declaring else "bomb.jpg")
    path.write_bytes(make(60000, 60000))
    assert path.stat().st_size < 2000
    with pytest.raises(ImageReadError, match=r"bomb\.(png|jpg) is 60000x60000 pixels.*"
                       r"SPACP_MAX_IMAGE_PIXELS"):
        decode_image(path)


def test_the_pixel_limit_is_the_users_to_change(tmp_path, monkeypatch):
    path = tmp_path / "a.png"
    write_image(path, np.zeros((32, 48, 3), np.uint8))
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "1000")
    with pytest.raises(ImageReadError, match="48x32 pixels"):
        decode_image(path)
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "1536")
    assert decode_image(path)[0].shape == (32, 48, 3)
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "lots")
    with pytest.raises(ValueError, match="SPACP_MAX_IMAGE_PIXELS must be a positive"):
        decode_image(path)
    # raised above OpenCV's own limit, the decoder's refusal is an ImageReadError too
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", str(10**10))
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(_png_declaring(60000, 60000))
    with pytest.raises(ImageReadError, match="bomb.png"):
        decode_image(bomb)


def test_predict_and_evaluate_refuse_a_bomb_and_skip_it_when_asked(route, models, tmp_path,
                                                                   capsys):
    a, _ = models
    src = tmp_path / "src"
    src.mkdir()
    for p in (route / "summer").glob("*.png"):
        (src / p.name).write_bytes(p.read_bytes())
    (src / "00003.png").write_bytes(_png_declaring(60000, 60000))
    assert main(["predict", str(a), str(src), str(tmp_path / "p"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "00003.png is 60000x60000" in err and "Traceback" not in err
    with pytest.warns(UserWarning, match="skipped"):
        assert main(["predict", str(a), str(src), str(tmp_path / "p"), "--quiet",
                     "--on-error", "skip"]) == 0
    assert len(list((tmp_path / "p").glob("*.png"))) == 11
    assert main(["evaluate", "--database", str(route / "winter"), "--queries", str(src),
                 "--matcher", "brief-gist", "--quiet"]) == 2
    assert "00003.png is 60000x60000" in capsys.readouterr().err


# ------------------------------------------------ 7. sizes from the command line
@pytest.mark.parametrize("argv", [
    ["route", "--size", "100000x100000"],
    ["extract-frames", "v.avi", "out", "--size", "100000x100000"],
    ["experiment", "season-pairs", "--data", "d", "--out", "o", "--train", "inf"],
    ["experiment", "season-pairs", "--data", "d", "--out", "o", "--train", "nan"],
    ["demo", "--train=-inf"],
    ["route", "--n-frames", "0"],
])
def test_sizes_from_the_command_line_are_bounded(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error: argument" in err and "Traceback" not in err


def test_library_sizes_are_bounded():
    with pytest.raises(ValueError, match="above the limit"):
        make_route(n_frames=2, image_size=(100000, 100000))
    from spacp.datasets import extract_frames

    with pytest.raises(ValueError, match="above the limit"):
        extract_frames("missing.avi", "out", size="100000x60000")


# ------------------------------------------------ 8. notebook pictures
def _png_pixels(png):
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    return image.shape[0] * image.shape[1]


def test_pictures_are_bounded_whatever_the_frames():
    from spacp.datasets import ImageSequence
    from spacp.types import Segmentation

    thin = ImageSequence.from_array(np.zeros((4, 3000, 2, 3), np.uint8))
    png = thin._repr_png_()  # (26 s and 2 GB of temporaries before: an 11 MB picture)
    assert len(png) < 200_000 and _png_pixels(png) < 4 * 700 * 700
    big = ImageSequence.from_array(np.zeros((2, 3000, 5000, 3), np.uint8))
    assert _png_pixels(big._repr_png_()) < 2 * 700 * 700  # large frames are shrunk
    seg = Segmentation.from_labels(np.zeros((3000, 4)), np.zeros((3000, 4), int))
    assert _png_pixels(seg._repr_png_()) <= 640 * 640


def test_empty_sequences_and_datasets_show_empty():
    from spacp.datasets import AlignedDataset, ImageSequence

    seq = ImageSequence.from_array(np.zeros((3, 8, 8, 3), np.uint8))[[]]
    assert _png_pixels(seq._repr_png_()) > 0
    data = AlignedDataset({"a": seq, "b": seq})
    assert _png_pixels(data._repr_png_()) > 0


def test_displays_with_odd_contents_do_not_raise():
    from spacp.experiments import ResultTable
    from spacp.metrics import PRCurve
    from spacp.place_recognition import Matches

    for m in (Matches(None, None), Matches([1, 2, 3], [0.5]), Matches(np.array([1]), None),
              Matches(np.array([0, 1]), np.array(["x", None], object)),
              Matches(np.arange(3), np.array([np.nan, 1.0, 2.0]))):
        assert "<b>Matches</b>" in m._repr_html_()
    assert "index has 3 entries but score 1" in Matches([1, 2, 3], [0.5])._repr_html_()
    curve = PRCurve(np.array([1.0, 0.5]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    for rows in ([{1: None, "ds": None}], [{"max_f": None}], [{0: 1.0}]):
        assert "<table>" in ResultTable("t", rows, [curve])._repr_html_()
    assert "<table>" in ResultTable("t", [])._repr_html_()


# ------------------------------------------------ 9. output paths checked before the work
def test_fit_with_the_model_path_as_its_cache_fails_before_training(route, tmp_path, capsys,
                                                                    monkeypatch):
    import spacp.predictor

    def no_training(*args, **kwargs):
        raise AssertionError("trained before the paths were checked")

    monkeypatch.setattr(spacp.predictor.AppearanceChangePredictor, "fit", no_training)
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "--source", str(route / "summer"), "--target", str(route / "winter"),
                 "-o", "same", "--cache", "same", "--quiet"]) == 2
    assert "same path" in capsys.readouterr().err
    assert not (tmp_path / "same").exists()


def _no_evaluation(monkeypatch):
    import spacp.metrics

    def fail(*args, **kwargs):
        raise AssertionError("evaluated before the output paths were checked")

    monkeypatch.setattr(spacp.metrics, "aligned_evaluation", fail)


def test_evaluate_out_in_a_folder_that_cannot_be_written_fails_first(route, capsys,
                                                                     monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("uses /proc, which takes no new files")
    _no_evaluation(monkeypatch)
    assert main(["evaluate", "--database", str(route / "winter"), "--queries",
                 str(route / "summer"), "--matcher", "brief-gist", "--out",
                 "/proc/spacp-results.json", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and ".spacp-tmp" not in err and "run the same command" not in err


def test_evaluate_predictions_into_a_folder_of_other_images_fails_first(route, models,
                                                                        capsys, monkeypatch):
    a, _ = models
    _no_evaluation(monkeypatch)
    before = sorted(p.name for p in route.iterdir())
    assert main(["evaluate", "--database", str(route / "winter"), "--queries",
                 str(route / "summer"), "--model", str(a), "--predictions", str(route),
                 "--matcher", "brief-gist", "--quiet"]) == 2
    assert "montage.png" in capsys.readouterr().err
    assert sorted(p.name for p in route.iterdir()) == before


def test_experiment_out_that_is_a_file_fails_first(route, capsys):
    assert main(["experiment", "season-pairs", "--data", str(route), "--out",
                 str(route / "montage.png"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and "run the same command" not in err


# ------------------------------------------------ 10. long file names
@pytest.mark.parametrize("length", [232, 250, 255])
def test_a_file_name_of_up_to_255_bytes_can_be_predicted(route, models, tmp_path, length):
    a, _ = models
    src = tmp_path / "src"
    src.mkdir()
    name = "é" * ((length - 4) // 2) + "a" * ((length - 4) % 2) + ".png"  # 2 bytes a letter
    assert len(os.fsencode(name)) == length
    (src / name).write_bytes((route / "summer" / "00000.png").read_bytes())
    out = tmp_path / "out"
    assert main(["predict", str(a), str(src), str(out), "--quiet"]) == 0
    assert (out / name).is_file()
    assert not list(out.glob(".spacp-tmp-*"))


def test_a_name_longer_than_the_file_system_takes_is_refused_first(route, tmp_path, capsys):
    assert main(["fit", "--source", str(route / "summer"), "--target", str(route / "winter"),
                 "-o", str(tmp_path / ("m" * 300 + ".spacp")), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "too long" in err and "run the same command" not in err
