"""``spacp map`` and ``spacp localise``: a folder, a video, JSON lines, Ctrl-C, bad input."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import spacp
from spacp._io import write_image
from spacp.cli import main
from spacp.place_recognition import OnlineMatches, OnlineSeqSLAM


def _smooth_frames(n, seed=0):
    """Frames a camera could give (smooth, so that a video codec keeps them)."""
    import cv2

    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (n, 8, 16), dtype=np.uint8)
    return np.stack([cv2.resize(f, (64, 32), interpolation=cv2.INTER_CUBIC) for f in small])


def _write_folder(folder, frames):
    folder.mkdir()
    for i, f in enumerate(frames):
        write_image(folder / f"{i:05d}.png", np.repeat(f[..., None], 3, axis=2))
    return folder


def _write_video(path, frames):
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 32))
    assert writer.isOpened()
    for f in frames:
        writer.write(np.repeat(f[..., None], 3, axis=2))
    writer.release()
    return path


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    root = tmp_path_factory.mktemp("localise")
    db = _smooth_frames(60)
    rng = np.random.default_rng(1)
    stream = np.clip(db[5:50].astype(int) + rng.integers(-12, 12, (45, 32, 64)), 0,
                     255).astype(np.uint8)
    return {"root": root, "db": db, "stream": stream,
            "db_dir": _write_folder(root / "db", db),
            "stream_dir": _write_folder(root / "stream", stream)}


@pytest.fixture(scope="module")
def map_file(place):
    path = place["root"] / "route.map"
    assert main(["map", str(place["db_dir"]), "-o", str(path), "--ds", "6", "--quiet"]) == 0
    return path


def _json_lines(text):
    rows = [json.loads(line) for line in text.splitlines()]
    return rows[:-1], rows[-1]["summary"]


def test_map_and_localise_a_folder_as_the_library(place, map_file, capsys):
    capsys.readouterr()
    assert main(["localise", str(map_file), str(place["stream_dir"]), "--json"]) == 0
    rows, summary = _json_lines(capsys.readouterr().out)
    frames = [np.repeat(f[..., None], 3, axis=2) for f in place["stream"]]
    online = OnlineSeqSLAM(ds=6).fit([np.repeat(f[..., None], 3, axis=2) for f in place["db"]])
    expected = OnlineMatches.concatenate([online.update_many(frames), online.finish()])
    assert [r["query"] for r in rows] == list(range(45))
    assert [r["frame"] for r in rows] == [f"{i:05d}.png" for i in range(45)]
    assert [-1 if r["database"] is None else r["database"] for r in rows] == \
        expected.index.tolist()
    got = np.array([np.nan if r["score"] is None else r["score"] for r in rows])
    np.testing.assert_allclose(got, expected.score, atol=1e-6)
    assert (expected.index[3:-3] == np.arange(8, 47)).all()  # the stream is db[5:50]
    assert summary["frames"] == summary["decided"] == 45 and summary["pending"] == 0
    assert summary["matched"] == 39 and summary["latency_frames"] == 3
    assert not summary["interrupted"]
    # the text form: one line a query, and the summary
    assert main(["localise", str(map_file), str(place["stream_dir"])]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[10] == (f"query 10 (00010.png): database frame {expected.index[10]}, "
                         f"score {expected.score[10]:.4f}")
    assert lines[0] == "query 0 (00000.png): no match"
    assert lines[-1].startswith("localised: 45 frames against 60 map frames, 45 decided "
                                "(39 matched, 6 without a match), 0 pending; latency 3")


def test_localise_a_video(place, map_file, capsys):
    video = _write_video(place["root"] / "stream.avi", place["stream"])
    capsys.readouterr()
    assert main(["localise", str(map_file), str(video), "--json", "--trajectory",
                 "trailing"]) == 0
    rows, summary = _json_lines(capsys.readouterr().out)
    assert summary["frames"] == 45 and summary["latency_frames"] == 0
    assert rows[7]["frame"] == "frame 7"
    index = np.array([-1 if r["database"] is None else r["database"] for r in rows])
    # trailing: the frame reached at the newest query (the stream is db[5:50]); the
    # codec's losses leave the sequence evidence intact
    correct = np.abs(index[6:] - np.arange(11, 50)) <= 1
    assert correct.mean() >= 0.9


def test_a_saved_seqslam_is_a_map_too(place, tmp_path, capsys):
    batch = spacp.place_recognition.SeqSLAM(ds=6).fit(
        [np.repeat(f[..., None], 3, axis=2) for f in place["db"]])
    spacp.save(batch, tmp_path / "batch.spacp")
    capsys.readouterr()
    assert main(["localise", str(tmp_path / "batch.spacp"), str(place["stream_dir"])]) == 0
    assert "45 decided (39 matched" in capsys.readouterr().out


def test_map_translated_once_by_a_model(cli_route, cli_model, tmp_path, capsys):
    from spacp.datasets import load_sequence

    root, path = cli_route, cli_model
    out = tmp_path / "winter.map"
    capsys.readouterr()
    assert main(["map", str(root / "spring"), "--model", str(path), "-o", str(out),
                 "--ds", "4", "--quiet"]) == 0
    assert "24 frames translated by" in capsys.readouterr().out
    online = spacp.load(out)
    predicted = spacp.load(path).predict(list(load_sequence(root / "spring")))
    expected = OnlineSeqSLAM(ds=4).fit(predicted)
    np.testing.assert_array_equal(online.database_features_, expected.database_features_)
    # built again: the predictions are reused, the map is the same
    assert main(["map", str(root / "spring"), "--model", str(path), "-o", str(out),
                 "--ds", "4", "--quiet"]) == 0
    assert "0 predicted, 24 kept" in capsys.readouterr().out
    assert main(["localise", str(out), str(root / "winter")]) == 0
    assert "24 frames against 24 map frames" in capsys.readouterr().out


def test_bad_input_names_what_is_wrong(place, map_file, cli_model, tmp_path, capsys):
    model_path = cli_model
    capsys.readouterr()
    assert main(["localise", str(model_path), str(place["stream_dir"])]) == 2
    err = capsys.readouterr().err
    assert f"MAP {model_path} holds a model of type AppearanceChangePredictor, not a map" in err
    assert main(["localise", str(tmp_path / "none.map"), str(place["stream_dir"])]) == 2
    assert "none.map not found" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["localise", str(map_file), str(tmp_path / "empty")]) == 2
    assert "error: STREAM: image folder" in capsys.readouterr().err
    assert main(["map", str(tmp_path / "empty"), "-o", str(tmp_path / "e.map")]) == 2
    assert "error: DATABASE: image folder" in capsys.readouterr().err
    _write_folder(tmp_path / "big", np.zeros((3, 48, 64), np.uint8))
    assert main(["localise", str(map_file), str(tmp_path / "big")]) == 2
    err = capsys.readouterr().err
    assert "00000.png: frame 0 has shape (48, 64, 3) but the map's frames have shape " \
           "(32, 64, 3) (a different size)" in err
    (tmp_path / "notes.txt").write_text("not a video")
    assert main(["localise", str(map_file), str(tmp_path / "notes.txt")]) == 2
    assert "OpenCV cannot read it as a video" in capsys.readouterr().err
    assert main(["map", str(place["db_dir"]), "--model", str(map_file), "-o",
                 str(tmp_path / "x.map")]) == 2
    assert "holds a model of type OnlineSeqSLAM, not a fitted SP-ACP predictor" in \
        capsys.readouterr().err


def test_ctrl_c_stops_cleanly_with_what_was_decided(tmp_path):
    """A long stream against a large map, interrupted after its first decisions."""
    rng = np.random.default_rng(2)
    db = rng.integers(0, 256, (6000, 32, 64), dtype=np.uint8)
    spacp.save(OnlineSeqSLAM().fit(np.repeat(db[..., None], 3, axis=3)), tmp_path / "big.map")
    video = _write_video(tmp_path / "long.avi", np.tile(db[:200], (15, 1, 1)))
    proc = subprocess.Popen([sys.executable, "-m", "spacp", "localise", str(tmp_path / "big.map"),
                             str(video), "--json"], stdout=subprocess.PIPE, bufsize=0)
    first = proc.stdout.readline().decode()  # unbuffered: nothing read past the line
    assert json.loads(first)["query"] == 0
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 130
    rows, summary = _json_lines(first + rest)
    assert summary["interrupted"] and 0 < summary["decided"] < 3000
    assert [r["query"] for r in rows] == list(range(summary["decided"]))
    assert summary["frames"] - summary["decided"] == 5  # the latency: decided at t + 5


def test_map_never_writes_over_a_frame_or_a_file_of_another_kind(place, tmp_path, capsys):
    """`spacp map DB -o DB/00000.png` used to replace the user's first database frame by
    the map (and a later load of DB then failed to decode it)."""
    frame = place["db_dir"] / "00000.png"
    before = frame.read_bytes()
    assert main(["map", str(place["db_dir"]), "-o", str(frame), "--quiet"]) == 2
    assert "-o" in capsys.readouterr().err and frame.read_bytes() == before
    assert main(["map", str(place["db_dir"]), "-o", str(tmp_path / "m.PNG")]) == 2
    assert not (tmp_path / "m.PNG").exists()
    notes = tmp_path / "notes.txt"
    notes.write_text("the robot's calibration")
    assert main(["map", str(place["db_dir"]), "-o", str(notes), "--quiet"]) == 2
    assert "not a spacp model file" in capsys.readouterr().err
    assert notes.read_text() == "the robot's calibration"
    again = tmp_path / "again.map"  # a map (or an empty file) is replaced
    again.touch()
    for _ in range(2):
        assert main(["map", str(place["db_dir"]), "-o", str(again), "--ds", "4"]) == 0
    assert spacp.load(again).ds == 4


def test_localise_into_a_closed_pipe_and_odd_streams(place, map_file, tmp_path, capsys):
    """`spacp localise ... | head -2` printed 'Broken pipe; check the path, its
    permissions and the free space' and exited 2; a truncated video ended silently."""
    proc = subprocess.run(f"{sys.executable} -m spacp localise {map_file} "
                          f"{place['stream_dir']} | head -2", shell=True,
                          capture_output=True, text=True, timeout=120,
                          executable="/bin/bash")
    assert len(proc.stdout.splitlines()) == 2 and proc.stderr == ""
    video = _write_video(tmp_path / "cut.avi", place["stream"]).read_bytes()
    (tmp_path / "cut.avi").write_bytes(video[:len(video) // 3])
    capsys.readouterr()
    assert main(["localise", str(map_file), str(tmp_path / "cut.avi"), "--json"]) == 0
    out, err = capsys.readouterr()
    _, summary = _json_lines(out)
    assert f"ended after {summary['frames']} of the 45 frames it announces" in err
    assert main(["localise", str(place["root"]), str(place["stream_dir"])]) == 2
    assert "is a folder, not a map file" in capsys.readouterr().err


def test_map_of_a_short_route_names_the_option(place, tmp_path, capsys):
    """A 5-frame route could not be mapped at all (the error said `use match_window`, an
    option `spacp map` did not have); `--ds 1000` on 60 frames wrote a map against which no
    query could ever match, silently."""
    short = _write_folder(tmp_path / "short", place["db"][:5])
    out = tmp_path / "short.map"
    assert main(["map", str(short), "-o", str(out), "--ds", "2"]) == 2
    assert "(--match-window)" in capsys.readouterr().err and not out.exists()
    assert main(["map", str(short), "-o", str(out), "--ds", "2", "--match-window", "2"]) == 0
    assert spacp.load(out).match_window == 2
    assert main(["map", str(place["db_dir"]), "-o", str(tmp_path / "long.map"), "--ds",
                 "1000"]) == 2
    err = capsys.readouterr().err
    assert "--ds 1000" in err and "no query can ever have a match" in err
    assert not (tmp_path / "long.map").exists()



@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (Linux)")
def test_map_checks_its_output_before_translating(cli_route, cli_model, tmp_path, capsys):
    predictions = tmp_path / "predicted"
    capsys.readouterr()
    assert main(["map", str(cli_route / "spring"), "--model", str(cli_model), "-o",
                 "/proc/winter.map", "--predictions", str(predictions), "--quiet"]) == 2
    assert "does not take new files" in capsys.readouterr().err  # even for root
    assert not predictions.exists()  # refused before anything was predicted
