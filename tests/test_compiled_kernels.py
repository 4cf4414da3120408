"""spacp's compiled kernels give the same results however they were built.

numba compiles a kernel the first time it runs and keeps the machine code in its cache
(``cache=True``); every later process loads it from there. Under ``random_state`` a result
must not depend on which of the two a process got: with ``fastmath``, SLIC's kernels
labelled route frame 136 (and 6 of 129,141 superpixels of 300 Nordland frames) one way when
compiled in the process and another when loaded from the cache, and every word, count and
prediction downstream moved with them. Each test runs the same work in two fresh
interpreters sharing an empty ``NUMBA_CACHE_DIR``: the first compiles every kernel, the
second loads them all.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import spacp

from helpers import shared_data_dir

#: the work both interpreters do, printing one JSON line of digests
_SCRIPT = r"""
import hashlib, json, sys
import numpy as np
from spacp import AppearanceChangePredictor, SuperpixelSegmenter
from spacp.datasets import load_aligned, make_route

def digest(arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]

out = {}
seg = SuperpixelSegmenter(n_segments=400)
route = make_route(n_frames=200, image_size=(32, 64), conditions=("summer", "winter"),
                   random_state=0)
summer, winter = list(route["summer"]), list(route["winter"])
out["route labels"] = digest(seg.transform(x).labels for x in summer)
acp = AppearanceChangePredictor(random_state=0, n_vocabularies=2, n_neighbors=3).set_params(
    segmenter__n_segments=400, vocabulary__n_words=256, dictionary__mass=0.75)
acp.fit(summer[100:160], winter[100:160])
out["word images"] = digest(acp.word_images(summer[130:140]))
out["predictions"] = digest(acp.predict(summer[130:140]))
if len(sys.argv) > 1:
    real = load_aligned(sys.argv[1])["summer"]
    out["nordland labels"] = digest(seg.transform(real[i]).labels for i in range(1100, 1400))
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def two_builds(tmp_path_factory):
    """The digests of the work done by an interpreter that compiled every kernel and by one
    that loaded them all from the cache (the real frames' too, where they are here)."""
    cache = tmp_path_factory.mktemp("numba-cache")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    # the spacp under test, whether installed or a checkout on sys.path
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(spacp.__file__).resolve().parent.parent)]
        + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    data = shared_data_dir()
    frames = data / "nordland_64x32" if data is not None else None
    args = [str(frames)] if frames is not None and frames.is_dir() else []
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", _SCRIPT, *args], env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
        if not runs[1:]:
            assert any(cache.rglob("*.nbi")), "numba cached nothing: the second run would compile"
    return runs


def test_kernels_compiled_and_loaded_from_the_cache_agree(two_builds):
    compiled, cached = two_builds
    for key in ("route labels", "word images", "predictions"):
        assert compiled[key] == cached[key], key


def test_kernels_agree_on_real_frames(two_builds):
    compiled, cached = two_builds
    if "nordland labels" not in compiled:
        pytest.skip("the real frames are not here (SPACP_DATA)")
    # a fifth of these frames were labelled apart by the two builds of the fastmath kernels
    assert compiled["nordland labels"] == cached["nordland labels"]
