"""spacp's compiled kernels give the same results however numba built them.

numba compiles a kernel the first time it runs and keeps the machine code in its cache
(``cache=True``); every later process loads it from there. Under ``random_state`` a result
must not depend on which of the two a process got: with ``fastmath``, SLIC's kernels
labelled 733 of the 3,566 shared Nordland 64x32 frames (route frame 136 among the built-in
route's) one way when compiled in the process and another when loaded from the cache, and
every word, count, prediction and match downstream moved with them. The tests run the same
work (segmentation, a fit, predictions, word images and SeqSLAM's matches) in two fresh
interpreters sharing an empty ``NUMBA_CACHE_DIR``: the first compiles every kernel the
work reaches and caches it, the second loads them all and compiles none.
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
from pathlib import Path
import numpy as np
import spacp
from spacp import AppearanceChangePredictor, SuperpixelSegmenter
from spacp.place_recognition import SeqSLAM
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
predicted = acp.predict(summer[130:160])
out["predictions"] = digest(predicted)
matches = SeqSLAM(ds=4).fit(predicted).predict(winter[130:160])
out["matches"] = digest([matches.index, matches.score])
out["spacp"] = str(Path(spacp.__file__).resolve())
if len(sys.argv) > 1:
    real = load_aligned(sys.argv[1])["summer"]
    out["nordland labels"] = digest(seg.transform(real[i]).labels for i in range(1100, 1400))
print(json.dumps(out))
"""


def _spacp_path(env):
    """``PYTHONPATH`` for the interpreters: the folder of the spacp under test first when it
    is a checkout (an installed spacp is found without it, and a site-packages folder put
    ahead of the standard library could shadow it)."""
    import site

    parent = Path(spacp.__file__).resolve().parent.parent
    sites = {Path(p).resolve() for p in [*site.getsitepackages(), site.getusersitepackages()]}
    rest = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    return os.pathsep.join(rest if parent in sites else [str(parent), *rest])


def _listing(folder):
    return {(p.relative_to(folder), p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def two_builds(tmp_path_factory):
    """The digests of the work done by an interpreter that compiled every kernel and by one
    that loaded them all from the cache (the real frames' too, where they are here)."""
    import numba

    if numba.config.DISABLE_JIT:
        pytest.skip("NUMBA_DISABLE_JIT: nothing is compiled")
    cache = tmp_path_factory.mktemp("numba-cache")
    here = tmp_path_factory.mktemp("cwd")  # not the checkout: "-c" puts the cwd on sys.path
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env["PYTHONPATH"] = _spacp_path(env)
    data = shared_data_dir()
    frames = data / "nordland_64x32" if data is not None else None
    args = [str(frames)] if frames is not None and frames.is_dir() else []
    runs, listings = [], []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", _SCRIPT, *args], env=env, cwd=here,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
        listings.append(_listing(cache))
    assert any(p.suffix == ".nbi" for p, _ in listings[0]), "numba cached nothing"
    assert listings[1] == listings[0], "the second interpreter compiled (and cached) again"
    assert runs[0]["spacp"] == runs[1]["spacp"] == str(Path(spacp.__file__).resolve())
    return runs


def test_kernels_compiled_and_loaded_from_the_cache_agree(two_builds):
    compiled, cached = two_builds
    for key in ("route labels", "word images", "predictions", "matches"):
        assert compiled[key] == cached[key], key


def test_kernels_agree_on_real_frames(two_builds):
    compiled, cached = two_builds
    if "nordland labels" not in compiled:
        pytest.skip("the real frames are not here (SPACP_DATA)")
    # 44 of these 300 frames were labelled apart by the two builds of the fastmath kernels
    assert compiled["nordland labels"] == cached["nordland labels"]
