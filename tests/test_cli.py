import json
import subprocess
import sys

import numpy as np
import pytest

from spacp.cli import main
from spacp.datasets import load_aligned


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "route" in out and "extract-frames" in out


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "spacp", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.startswith("spacp ")


def test_route_writes_aligned_folders_and_resumes(tmp_path, capsys):
    args = ["route", "--out", str(tmp_path), "--n-frames", "5", "--size", "56x32",
            "--conditions", "summer", "winter", "--quiet"]
    assert main(args) == 0
    data = load_aligned({c: tmp_path / c for c in ("summer", "winter")})
    assert data.n_frames == 5 and data.image_shape == (32, 56, 3)
    assert (tmp_path / "montage.png").is_file()
    before = np.asarray(data["winter"])
    (tmp_path / "winter" / "00003.png").unlink()  # an interrupted run
    capsys.readouterr()
    assert main(args) == 0
    assert "wrote 1 frames (9 already there)" in capsys.readouterr().out
    np.testing.assert_array_equal(np.asarray(data["winter"]), before)


def test_bad_input_gives_a_clear_message(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["route", "--size", "huge"])
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["extract-frames", str(tmp_path / "missing.avi"), str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.fixture(scope="module")
def route_dir(cli_route):
    return cli_route


@pytest.fixture(scope="module")
def model(cli_model):
    return cli_model


def test_fit_writes_a_loadable_model_and_removes_its_cache(model):
    from spacp import load

    acp = load(model)
    assert acp.get_params()["segmenter__n_segments"] == 60 and acp.memory is None
    assert not model.with_name(model.name + ".cache").exists()


def test_predict_resumes_and_matches_the_library(route_dir, model, tmp_path, capsys):
    from spacp import load
    from spacp.datasets import load_sequence

    out = tmp_path / "pred"
    args = ["predict", str(model), str(route_dir / "spring"), str(out), "--quiet"]
    assert main(args) == 0
    first = np.asarray(load_sequence(out))
    expected = load(model).predict(list(load_sequence(route_dir / "spring")))
    np.testing.assert_array_equal(first, np.stack(expected))
    (out / "00005.png").unlink()  # as if interrupted
    capsys.readouterr()
    assert main(args) == 0
    assert "predicted 1 images" in capsys.readouterr().out
    np.testing.assert_array_equal(np.asarray(load_sequence(out)), first)


def test_evaluate_with_and_without_model(route_dir, model, tmp_path, capsys):
    import json

    base = ["evaluate", "--database", str(route_dir / "winter"), "--queries",
            str(route_dir / "spring"), "--quiet"]
    assert main(base + ["--matcher", "seqslam", "--ds", "4"]) == 0
    assert "seqslam (direct): max F-score" in capsys.readouterr().out
    out = tmp_path / "ev.json"
    assert main(base + ["--matcher", "brief-gist", "--model", str(model), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["model"] == str(model) and 0 <= result["max_f"] <= 1
    assert result["translate"] == "queries"
    assert len(list((tmp_path / "ev.json.predicted").glob("*.png"))) == 24
    best = max(result["direct"]["max_f"], result["direct_swapped"]["max_f"])
    assert result["vs_best_direct"] == pytest.approx(result["max_f"] - best)
    printed = capsys.readouterr()
    assert "translated queries" in printed.out and "over the better" in printed.out
    assert ("warning: translated queries scored below" in printed.err) == (
        result["vs_best_direct"] < 0)


def test_evaluate_translates_the_database(route_dir, model, tmp_path, capsys):
    """--translate database predicts the --database folder (the model's source condition)
    and matches the real --queries against it: as SeqSLAM fed by hand."""
    from spacp import load
    from spacp.datasets import load_sequence
    from spacp.metrics import aligned_curve
    from spacp.place_recognition import SeqSLAM

    out = tmp_path / "ev.json"
    assert main(["evaluate", "--database", str(route_dir / "spring"), "--queries",
                 str(route_dir / "winter"), "--model", str(model), "--translate", "database",
                 "--ds", "4", "--out", str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    predicted = load(model).predict(load_sequence(route_dir / "spring"))
    c = aligned_curve(SeqSLAM(ds=4), predicted, load_sequence(route_dir / "winter"))
    assert result["max_f"] == pytest.approx(c.max_f_score())
    assert result["params"]["enhance"] == "database"


def test_evaluate_moving_only_leaves_the_still_frames_out(route_dir, model, tmp_path, capsys):
    """A stop of 4 repeated frames: --moving-only matches the other 24 frames, as SeqSLAM
    fed by hand with them."""
    from spacp import load
    from spacp._io import write_image
    from spacp.datasets import load_sequence
    from spacp.metrics import aligned_curve
    from spacp.place_recognition import SeqSLAM

    order = list(range(11)) + [10] * 4 + list(range(11, 24))
    for c in ("spring", "winter"):
        frames = load_sequence(route_dir / c)
        for k, i in enumerate(order):
            write_image(tmp_path / c / f"{k:05d}.png", frames[i])
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--database", str(tmp_path / "spring"), "--queries",
                 str(tmp_path / "winter"), "--model", str(model), "--translate", "database",
                 "--ds", "4", "--moving-only", "--out", str(out), "--quiet"]) == 0
    assert "moving frames only: 4 still frames of 28 left out" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["still_frames_left_out"] == 4
    spring, winter = (load_sequence(route_dir / c) for c in ("spring", "winter"))
    c = aligned_curve(SeqSLAM(ds=4), load(model).predict(spring), winter)
    assert result["max_f"] == pytest.approx(c.max_f_score())
    swapped = aligned_curve(SeqSLAM(ds=4), winter, spring)
    assert result["direct_swapped"]["max_f"] == pytest.approx(swapped.max_f_score())


def test_experiment_command_writes_its_table(route_dir, tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "seqslam-sequence-lengths", "--data", str(route_dir), "--out",
                 str(out), "--train", "12", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| SeqSLAM | 10 | database | spring | predicted |" in printed
    assert "| SeqSLAM | 10 | queries | winter | blurred |" in printed
    for suffix in (".json", ".md", ".png"):
        assert (out / f"seqslam-sequence-lengths{suffix}").is_file()
    assert main(["experiment", "seqslam-sequence-lengths", "--data", str(route_dir), "--out",
                 str(out), "--train", "12", "--quiet", "--translate", "queries",
                 "--enhance", "database"]) == 0
    doc = json.loads((out / "seqslam-sequence-lengths.json").read_text())
    assert {r["translate"] for r in doc["rows"]} == {"queries"}
    assert doc["info"]["enhance"] == "database"
    for suffix in (".json", ".md", ".png"):
        assert (out / f"seqslam-sequence-lengths{suffix}").is_file()


@pytest.mark.parametrize("args, message", [
    (["fit", "--source", "nowhere", "--target", "nowhere", "-o", "m.spacp"], "nowhere"),
    (["predict", "missing.spacp", ".", "out"], "does not exist"),
    (["evaluate", "--database", "nowhere", "--queries", "."], "nowhere"),
])
def test_commands_name_what_is_wrong(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_fit_rejects_unpaired_folders(route_dir, tmp_path, capsys):
    from spacp._io import write_image

    for i in range(3):
        write_image(tmp_path / "few" / f"{i}.png", np.zeros((48, 85, 3), np.uint8))
    assert main(["fit", "--source", str(route_dir / "spring"), "--target", str(tmp_path / "few"),
                 "-o", str(tmp_path / "m.spacp"), "--quiet"]) == 2
    assert "--source: 24 in" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fit", "--source", "a", "--target", "b", "-o", "m", "--mass", "2"])
    assert "mass must be" in capsys.readouterr().err


@pytest.mark.parametrize("text, want", [("-0", "0.0"), ("0", "0.0"), ("0.25", "0.25"),
                                        ("1", "1.0")])
def test_fractions_read_as_the_numbers_they_are(text, want):
    """--mass and --source-share: -0 is 0 (a model file, a manifest and a report record
    it, and "-0.0" there would read as another share)."""
    from spacp.cli import _mass, _share

    assert repr(_share(text)) == want
    if text not in ("-0", "0"):
        assert repr(_mass(text)) == want


@pytest.mark.parametrize("text", ["wta", "WTA", "wta ", " Wta", "0.5 "])
def test_mass_reads_wta_as_it_reads_a_number(text):
    """Spaces around --mass are read past for 'wta' as float() reads past them for a
    number ("wta " was refused with "mass must be 'wta' or ...")."""
    from spacp.cli import _mass

    assert _mass(text) == ("wta" if "w" in text.lower() else 0.5)


@pytest.mark.parametrize("parse, text", [("_mass", "0"), ("_mass", "-0"), ("_mass", "nan"),
                                         ("_mass", "inf"), ("_mass", "x"), ("_share", "nan"),
                                         ("_share", "-0.1"), ("_share", "1.5"), ("_share", "x")])
def test_fractions_out_of_range_are_refused_with_the_range(parse, text):
    import argparse

    import spacp.cli

    with pytest.raises(argparse.ArgumentTypeError) as err:
        getattr(spacp.cli, parse)(text)
    assert ("(0, 1]" if parse == "_mass" else "[0, 1]") in str(err.value)
    assert repr(text) in str(err.value)


@pytest.mark.parametrize("command", [["route"], ["demo"], ["extract-frames", "v.avi", "out"]])
def test_every_size_is_width_x_height_and_the_other_order_is_refused(command, capsys):
    from spacp.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(command + ["--size", "214x120"]).size == (120, 214)
    with pytest.raises(SystemExit):
        parser.parse_args(command + ["--size", "120x214"])
    err = capsys.readouterr().err
    assert "reads as 120 wide and 214 tall" in err and "did you mean 214x120" in err


def test_info_into_a_closed_pipe_stops_quietly(tmp_path):
    """`spacp info model | head -1`: the reader closes the pipe before spacp writes; spacp
    stops with SIGPIPE's status and no error (it said "Broken pipe; check the path, its
    permissions and the free space" and exited 2)."""
    from pathlib import Path

    model = Path(__file__).parent / "data" / "model-format-1.spacp"
    proc = subprocess.Popen([sys.executable, "-m", "spacp", "info", str(model)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the interpreter has even started: every write hits EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert err == ""


def test_evaluate_names_a_ds_longer_than_the_sequences(route_dir, capsys):
    """24 frames and --ds 40: no query can have a match, which scored a max F of 0 (a
    number that measures nothing); now the setting is named."""
    assert main(["evaluate", "--database", str(route_dir / "winter"), "--queries",
                 str(route_dir / "spring"), "--matcher", "seqslam", "--ds", "40",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--ds 40: ds=40 needs trajectories over 41 queries" in err and "24 queries" in err


def test_evaluate_takes_the_match_window_its_advice_names(route_dir, tmp_path, capsys):
    """SeqSLAM's no-second-best reason advises a smaller match_window; evaluate had no
    option for it. --match-window reaches the matcher, names itself when it leaves no
    second best, and is refused for the matchers that have none."""
    import json

    base = ["evaluate", "--database", str(route_dir / "winter"), "--queries",
            str(route_dir / "spring"), "--quiet"]
    assert main(base + ["--ds", "4", "--match-window", "30"]) == 2  # wider than the database
    assert ("--match-window 30: match_window=30 excludes 31 frames around a match, but the "
            "database has 24" in capsys.readouterr().err)
    assert main(base + ["--ds", "20", "--match-window", "16"]) == 2  # no start has a rival
    err = capsys.readouterr().err
    assert "--match-window 16: match_window=16 excludes 8 trajectory starts" in err
    assert "use match_window <" in err
    out = tmp_path / "ev.json"
    assert main(base + ["--ds", "4", "--match-window", "2", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["params"]["match_window"] == 2
    assert main(base + ["--ds", "4", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["params"]["match_window"] == 10  # SeqSLAM's default
    assert main(base + ["--matcher", "brief-gist", "--match-window", "4"]) == 2
    assert "--match-window is SeqSLAM's, not brief-gist's" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(base + ["--match-window", "-1"])
    assert "expected an integer >= 0, got -1" in capsys.readouterr().err


def test_evaluate_checks_the_other_baseline_before_predicting(route_dir, model, tmp_path,
                                                              capsys):
    """With --model and --ground-truth the folders may differ in length; the other
    direct baseline (the queries folder as the database) was never checked: 12 queries
    against 24 frames scored it a max F of 0 that measured nothing (or, with 11, failed
    after every prediction was made). Now it is refused by name before any prediction."""
    import shutil

    queries = tmp_path / "q12"
    queries.mkdir()
    for f in sorted((route_dir / "spring").glob("*.png"))[:12]:
        shutil.copy(f, queries / f.name)
    gt = np.zeros((12, 24), bool)
    gt[np.arange(12), np.arange(12)] = True
    np.save(tmp_path / "gt.npy", gt)
    out = tmp_path / "ev.json"
    args = ["evaluate", "--database", str(route_dir / "winter"), "--queries", str(queries),
            "--ground-truth", str(tmp_path / "gt.npy"), "--model", str(model), "--out",
            str(out), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--match-window 10 (the other direct baseline matches --database" in err
    assert "no query would have a second best" in err
    assert not (tmp_path / "ev.json.predicted").exists() and not out.exists()
    assert main(args + ["--match-window", "2", "--ds", "4"]) == 0  # both ways can match
    assert json.loads(out.read_text())["direct_swapped"]["max_f"] > 0
