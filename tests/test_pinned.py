"""Pins spacp's outputs bit for bit: predictions, word images, the inverse's predictions,
the vocabularies' words, the dictionary's counts and every matcher's matches on a small
built-in route. Recorded before the redesign of issue 12 (``python tests/test_pinned.py``
prints the digests; the file holds them), so that a refactoring that changes a single pixel
or a single match fails here. A deliberate change of results re-records them and says why
in its commit."""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

PINS = Path(__file__).parent / "data" / "pinned.json"


def _environment():
    """The versions the digests depend on (float rounding in numpy, OpenCV and numba)."""
    import cv2
    import numba
    import scipy
    import sklearn

    return {"numpy": np.__version__, "opencv": cv2.__version__, "numba": numba.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}


def _digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def _scores(matches):
    # scores pinned to 1e-9: bit-identical kernels give identical floats; this only guards
    # against the printing of a float, not against a changed result
    return np.round(np.asarray(matches.score, np.float64), 9)


def compute():
    from spacp import AppearanceChangePredictor
    from spacp.datasets import make_route
    from spacp.place_recognition import BriefGist, FabMap, SeqSLAM

    route = make_route(n_frames=40, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=0)
    summer, winter = route["summer"], route["winter"]
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=120, vocabulary__n_words=81, dictionary__mass=0.75)
    acp.fit(summer[:20], winter[:20])
    test = list(summer[20:])
    # issue 23 made ordered dithering the default way to integers; rounding (dither=False)
    # must still give the predictions pinned before it, bit for bit
    rounded = _digest(*acp.set_params(dither=False).predict(test))
    acp.set_params(dither=True)
    predicted = acp.predict(test)
    out = {
        "predict_rounded": rounded,
        "words_source": _digest(acp.vocabulary_source_.cluster_centers_,
                                acp.vocabulary_source_.word_patches_),
        "words_target": _digest(acp.vocabulary_target_.cluster_centers_,
                                acp.vocabulary_target_.word_patches_),
        "dictionary": _digest(acp.dictionary_.counts_.toarray()),
        "predict": _digest(*predicted),
        "predict_wta": _digest(*acp.set_params(dictionary__mass="wta").predict(test[:5])),
        "word_images": _digest(*acp.word_images(test[:5])),
        "word_images_target": _digest(*acp.word_images(list(winter[20:25]), "target")),
        "inverse": _digest(*acp.set_params(dictionary__mass=0.75).inverse().predict(
            list(winter[20:25]))),
        "float_predict": _digest(acp.predict(np.asarray(test[0], np.float32) / 255)),
    }
    # nodes of more than _kmeans._SAMPLE points (Lloyd on a sample of them), which the
    # route above never reaches and real frames always do
    from spacp import HierarchicalVocabulary

    X = np.random.default_rng(0).random((50_000, 16), dtype=np.float32)
    voc = HierarchicalVocabulary(n_words=81, depth=2, random_state=0).fit(X)
    out["vocabulary_large_nodes"] = _digest(voc.node_centers_, voc.predict(X))
    database = list(winter[20:])
    for name, matcher in (("seqslam", SeqSLAM(ds=4)), ("seqslam_queries",
                                                       SeqSLAM(ds=4, enhance="queries")),
                          ("brief_gist", BriefGist()), ("fabmap", FabMap(random_state=0))):
        m = matcher.fit(database).predict(predicted)
        out[name] = _digest(np.asarray(m.index), _scores(m))
    return out


@pytest.mark.skipif(not PINS.exists(), reason="no pins recorded")
def test_outputs_are_bit_identical_to_the_pinned_ones():
    expected = json.loads(PINS.read_text())
    recorded = expected.pop("environment")
    if recorded != _environment():  # other libraries round floats differently
        pytest.skip(f"pins recorded with {recorded}, this is {_environment()}")
    got = compute()
    assert got.keys() == expected.keys()
    changed = [k for k in got if got[k] != expected[k]]
    assert not changed, f"outputs changed: {changed}"


if __name__ == "__main__":
    result = compute()
    if "--record" in sys.argv:
        PINS.write_text(json.dumps({"environment": _environment(), **result}, indent=1) + "\n")
    print(json.dumps(result, indent=1))
