"""Interrupted runs: kill a command in mid-run (SIGKILL, no cleanup), run it again, and get
exactly what an uninterrupted run gives; no half-written file is ever visible."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from spacp._io import decode_image
from spacp.cli import main


def _spacp(*args):
    return [sys.executable, "-m", "spacp", *map(str, args)]


def _kill_when(proc, ready, timeout=120):
    """SIGKILL ``proc`` as soon as ``ready()`` holds (fail if it finished first)."""
    t = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            pytest.fail("the command finished before it could be interrupted")
        if time.monotonic() - t > timeout:
            proc.kill()
            pytest.fail("the command made no progress")
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL


@pytest.fixture(scope="module")
def route_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("route")
    assert main(["route", "--out", str(root), "--n-frames", "60", "--size", "107x60",
                 "--conditions", "spring", "winter", "--quiet"]) == 0
    return root


def _visible_files_are_complete(folder):
    for p in folder.iterdir():
        if p.name.startswith("."):
            continue  # a temporary file of the killed run; never read as output
        decode_image(p)  # raises on a truncated file


def test_killed_fit_resumes_from_its_cache(route_dir, tmp_path):
    model = tmp_path / "m.spacp"
    cache = tmp_path / "m.spacp.cache"
    args = ["fit", "--source", route_dir / "spring", "--target", route_dir / "winter", "-o",
            model, "--n-superpixels", "150", "--n-words", "81", "--quiet"]
    proc = subprocess.Popen(_spacp(*args))
    cached = lambda: len(list(cache.rglob("output.pkl"))) >= 20
    _kill_when(proc, cached)
    assert not model.exists()
    n_before = len(list(cache.rglob("output.pkl")))
    assert main([str(a) for a in args]) == 0
    assert not cache.exists()  # removed after success
    # the same model as an uninterrupted run
    fresh = tmp_path / "fresh.spacp"
    assert main([str(a) for a in args[:5]] + ["-o", str(fresh)] + [str(a) for a in args[7:]]) == 0
    from spacp import load
    from spacp.datasets import load_sequence

    frames = list(load_sequence(route_dir / "spring"))[:5]
    for a, b in zip(load(model).predict(frames), load(fresh).predict(frames)):
        np.testing.assert_array_equal(a, b)
    assert n_before >= 20


def test_killed_predict_resumes_and_writes_whole_files(route_dir, tmp_path):
    model = tmp_path / "m.spacp"
    assert main(["fit", "--source", str(route_dir / "spring"), "--target",
                 str(route_dir / "winter"), "-o", str(model), "--n-superpixels", "100",
                 "--n-words", "81", "--quiet"]) == 0
    out = tmp_path / "pred"
    proc = subprocess.Popen(_spacp("predict", model, route_dir / "spring", out, "--quiet"))
    _kill_when(proc, lambda: out.exists() and len(list(out.glob("*.png"))) >= 16)
    _visible_files_are_complete(out)
    done = len(list(out.glob("*.png")))
    assert 16 <= done < 60
    assert main(["predict", str(model), str(route_dir / "spring"), str(out), "--quiet"]) == 0
    assert not list(out.glob(".spacp-tmp-*")), "the rerun left the killed run's temporary files"
    assert [p.name for p in out.glob(".*")] == [".spacp-predictions.json"]
    reference = tmp_path / "reference"
    assert main(["predict", str(model), str(route_dir / "spring"), str(reference),
                 "--quiet"]) == 0
    names = sorted(p.name for p in reference.glob("*.png"))
    assert sorted(p.name for p in out.glob("*.png")) == names
    for name in names:
        np.testing.assert_array_equal(decode_image(out / name)[0],
                                      decode_image(reference / name)[0])
