"""A hostile review of benchmarks/bench_dither_phase.py (issue 23's quantisation check):
what it compares must be spacp's own dither, and its command line must refuse what it
cannot run before it fits anything; each test says what went wrong before its fix."""

import json

import numpy as np
import pytest

from helpers import load_benchmark, write_frames


@pytest.fixture
def bench():
    return load_benchmark("bench_dither_phase")  # which imports bench_seed_lottery


@pytest.mark.parametrize("shape", [(21, 37), (21, 37, 3)])
def test_the_fixed_way_is_spacps_dither(bench, shape):
    """The benchmark's ``fixed`` quantisation is what ``predict`` hands back: spacp's
    ordered dither of a float prediction into the caller's uint8 (checked on the fits too,
    against ``predict`` itself; here on a float image of odd size, grey and RGB)."""
    from spacp._pixels import from_float

    image = np.random.default_rng(0).random(shape, dtype=np.float32)
    like = np.zeros(shape, np.uint8)
    want = from_float(image, like, dither=True)
    got = bench.quantise(image, bench.thresholds("fixed", 0, shape))
    np.testing.assert_array_equal(got, want)


def test_the_frame_way_keeps_every_threshold_once_a_block(bench):
    """Shifted frame by frame, every aligned 8 x 8 block still takes each of the 64
    thresholds once (so a block keeps its mean), and frames differ."""
    from spacp._pixels import BAYER_THRESHOLDS

    own = np.sort(BAYER_THRESHOLDS.ravel())
    seen = []
    for i in range(10):
        t = bench.thresholds("frame", i, (16, 24))
        for y in (0, 8):
            for x in (0, 8, 16):
                np.testing.assert_array_equal(np.sort(t[y:y + 8, x:x + 8].ravel()), own)
        seen.append(t[:8, :8].tobytes())
    assert len(set(seen)) > 5
    noise = bench.thresholds("tpdf", 3, (16, 24))
    assert noise.shape == (16, 24) and -0.5 <= noise.min() and noise.max() <= 1.5
    np.testing.assert_array_equal(noise, bench.thresholds("tpdf", 3, (16, 24)))


@pytest.fixture
def frames(tmp_path):
    from spacp.datasets import make_route

    (tmp_path / "frames").mkdir()
    return write_frames(tmp_path / "frames", make_route(
        n_frames=12, image_size=(32, 64), conditions=("summer", "winter"), random_state=0))


def _stub(calls):
    def run_one(data, fold, pairs, seed):
        calls.append((fold, pairs, seed))
        s = {"all": {"database": 0.9, "queries": 0.9}, "moving": {"database": 0.9,
                                                                  "queries": 0.9}}
        return {"fold": fold, "pairs": pairs, "seed": seed, "fit_seconds": 0.0,
                "fixed": s, "frame": s, "tpdf": s}
    return run_one


def test_an_argument_given_twice_is_fitted_once_and_a_rerun_resumes(bench, frames, tmp_path,
                                                                     monkeypatch, capsys):
    """Before: ``--seeds 2 2`` fitted seed 2 twice, wrote two records and the table
    showed the seed twice."""
    calls = []
    monkeypatch.setattr(bench, "run_one", _stub(calls))
    out = tmp_path / "dp.jsonl"
    argv = ["--data", str(frames), "--folds", "1", "1", "--pairs", "4", "4", "--seeds", "2",
            "2", "3", "--out", str(out)]
    bench.main(argv)
    assert calls == [(1, 4, 2), (1, 4, 3)]
    assert [json.loads(line)["seed"] for line in out.read_text().splitlines()] == [2, 3]
    assert "| 1 x 4 | fixed | 0.900 0.900 | 0.000 |" in capsys.readouterr().out
    bench.main(argv)  # everything on file: nothing fitted again
    assert calls == [(1, 4, 2), (1, 4, 3)]


@pytest.mark.parametrize("args, message", [
    (["--pairs", "4", "99"], "--pairs must be between 2 and 10"),
    (["--pairs", "1"], "--pairs must be between 2 and 10"),
    (["--pairs", "4", "--out", "{tmp}"], "not a file in an existing folder"),
    (["--pairs", "4", "--out", "{tmp}/missing/dp.jsonl"], "not a file in an existing folder"),
    (["--pairs", "4", "--out", "{tmp}/list.jsonl"], "holds no records of this benchmark"),
])
def test_what_cannot_run_is_refused_before_any_fit(bench, frames, tmp_path, monkeypatch,
                                                   capsys, args, message):
    """Before: ``--pairs`` out of range was found after the sizes that fit had run, and a
    bad ``--out`` (a folder, a missing folder, a file of other JSON) was a traceback, the
    missing folder's after the first fit."""
    monkeypatch.chdir(tmp_path)  # the default --out, never written here
    (tmp_path / "list.jsonl").write_text("[1, 2]\n{}\n")
    calls = []
    monkeypatch.setattr(bench, "run_one", _stub(calls))
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    with pytest.raises(SystemExit) as exc:
        bench.main(["--data", str(frames), "--folds", "1", *args])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert calls == []
