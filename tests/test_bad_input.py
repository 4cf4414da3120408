"""Bad input, tried systematically: every case gets a clear error that names what is wrong,
and no case modifies the caller's arrays."""

import copy

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import (
    AppearanceChangePredictor,
    HierarchicalVocabulary,
    SuperpixelDescriptor,
    SuperpixelSegmenter,
    TranslationDictionary,
)
from spacp.metrics import precision_recall
from spacp.persistence import IncompatibleModelError
from spacp.place_recognition import BriefGist, FabMap, SeqSLAM

RNG = np.random.default_rng(0)
GOOD = [(RNG.random((60, 64, 3)) * 255).astype(np.uint8) for _ in range(3)]


def _acp(**kw):
    return AppearanceChangePredictor(random_state=0, **kw).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8)


@pytest.fixture(scope="module")
def fitted():
    return _acp().fit(GOOD, GOOD[::-1])


def _bad_images():
    """(name, image, message): one bad image each."""
    f = GOOD[0] / 255.0
    nan, inf, big = f.copy(), f.copy(), f.copy()
    nan[3, 4, 1] = np.nan
    inf[5, 6, 0] = np.inf
    big[0, 0, 0] = 2.0
    return [
        ("int64", GOOD[0].astype(np.int64), "dtype int64"),
        ("int8", GOOD[0].astype(np.int8), "dtype int8"),
        ("complex", f.astype(complex), "dtype complex"),
        ("object", GOOD[0].astype(object), "dtype object"),
        ("bool", GOOD[0] > 100, "boolean"),
        ("nan", nan, "NaN or inf pixels .first at row 3, column 4"),
        ("inf", inf, "NaN or inf pixels .first at row 5, column 6"),
        ("float-range", big, r"values in \[0, 2\]"),
        ("rgba", np.dstack([GOOD[0], GOOD[0][..., :1]]), "4 channels"),
        ("two-channel", GOOD[0][..., :2], r"shape \(60, 64, 2\)"),
        ("1-d", GOOD[0][0, :, 0], r"shape \(64,\)"),
        ("tiny", GOOD[0][:1], "1 pixels|too small|64x1"),
        ("empty-image", np.zeros((0, 5, 3), np.uint8), "too small|0x"),
        ("ragged", [[1, 2], [3]], "not an array"),
    ]


def _consumers(fitted):
    """(name, function of a list of images): every public entry that takes images."""
    seqslam = SeqSLAM(image_size=(32, 32), ds=2).fit(GOOD)
    brief = BriefGist().fit(GOOD)
    return [
        ("segmenter", lambda ims: SuperpixelSegmenter(n_segments=10).transform(ims)),
        ("predictor.fit X", lambda ims: _acp().fit(ims, GOOD[:len(ims)])),
        ("predictor.fit y", lambda ims: _acp().fit(GOOD[:len(ims)], ims)),
        ("predictor.predict", fitted.predict),
        ("predictor.word_images", fitted.word_images),
        ("SeqSLAM.fit", lambda ims: SeqSLAM(ds=2).fit(ims)),
        ("SeqSLAM.predict", seqslam.predict),
        ("BriefGist.fit", lambda ims: BriefGist().fit(ims)),
        ("BriefGist.predict", brief.predict),
        ("FabMap.fit", lambda ims: FabMap(n_words=4).fit(ims)),
    ]


IMAGE_CASES = [(c, b) for c in range(10) for b in range(len(_bad_images()))]


@pytest.mark.parametrize("consumer, bad", IMAGE_CASES)
def test_bad_images_are_named_and_inputs_untouched(consumer, bad, fitted):
    name, image, message = _bad_images()[bad]
    cname, call = _consumers(fitted)[consumer]
    images = [GOOD[0], image, GOOD[1]]
    before = copy.deepcopy(images)
    with pytest.raises(ValueError, match=message) as exc:
        call(images)
    if name not in ("ragged",):
        assert "image 1" in str(exc.value), f"{cname}: the message does not name image 1"
    for a, b in zip(images, before):
        assert _same(a, b), f"{cname} modified the caller's {name} image"


def _same(a, b):
    if isinstance(a, np.ndarray):
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        if a.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    return a == b


COLLECTION_CASES = [
    ("empty list", lambda f: f.predict([]), ValueError, "X is empty"),
    ("empty fit", lambda f: _acp().fit([], []), ValueError, "X is empty"),
    ("one image to fit", lambda f: _acp().fit(GOOD[0], GOOD[1]), ValueError, "single image"),
    ("X and y lengths", lambda f: _acp().fit(GOOD, GOOD[:2]), ValueError,
     "X has 3 images but y has 2"),
    ("X and y sizes", lambda f: _acp().fit(GOOD[:2], [GOOD[0], GOOD[1][:50]]), ValueError,
     r"pair 1: X\[1\] is 64x60 but y\[1\] is 64x50"),
    ("not a list", lambda f: f.predict("frames/"), ValueError, "list of images"),
    ("None", lambda f: f.predict(None), ValueError, "list of images"),
    ("5-d array", lambda f: f.predict(np.zeros((1, 2, 8, 8, 3))), ValueError, "shape"),
    ("matcher empty", lambda f: SeqSLAM().fit([]), ValueError, "X is empty"),
    ("precision_recall shapes", lambda f: precision_recall(np.zeros(3), np.zeros(4)),
     ValueError, "3|4"),
]


@pytest.mark.parametrize("name, call, error, message", COLLECTION_CASES,
                         ids=[c[0] for c in COLLECTION_CASES])
def test_bad_collections(name, call, error, message, fitted):
    with pytest.raises(error, match=message):
        call(fitted)


def test_grey_rgb_and_dtypes_are_accepted_and_respected(fitted):
    """The good inputs next to the bad ones: grey, (H, W, 1), RGB; uint8, uint16, float."""
    rgb = GOOD[0]
    cases = [rgb, rgb[..., 0], rgb[..., :1], rgb.astype(np.uint16) * 257, rgb / 255.0,
             (rgb / 255.0).astype(np.float32)]
    for image in cases:
        before = image.copy()
        out = fitted.predict(image)
        assert out.dtype == image.dtype and out.shape == image.shape
        np.testing.assert_array_equal(image, before)
    # a grey source with an RGB target is a valid pair (aligned pixels, any channels)
    _acp().fit([GOOD[0][..., 0], GOOD[1]], [GOOD[0], GOOD[1][..., 0]])


NOT_FITTED = [
    ("predictor.predict", lambda: _acp().predict(GOOD)),
    ("predictor.transform", lambda: _acp().transform(GOOD)),
    ("predictor.word_images", lambda: _acp().word_images(GOOD)),
    ("predictor.inverse", lambda: _acp().inverse()),
    ("vocabulary.predict", lambda: HierarchicalVocabulary().predict(np.zeros((2, 159)))),
    ("dictionary.translation_matrix", lambda: TranslationDictionary().translation_matrix()),
    ("SeqSLAM.predict", lambda: SeqSLAM().predict(GOOD)),
    ("SeqSLAM.difference_matrix", lambda: SeqSLAM().difference_matrix(GOOD)),
    ("BriefGist.decision_function", lambda: BriefGist().decision_function(GOOD)),
    ("FabMap.predict", lambda: FabMap().predict(GOOD)),
]


@pytest.mark.parametrize("name, call", NOT_FITTED, ids=[c[0] for c in NOT_FITTED])
def test_not_fitted(name, call):
    with pytest.raises(NotFittedError):
        call()


BAD_PARAMS = [
    ("n_segments=0", lambda: SuperpixelSegmenter(n_segments=0).transform(GOOD[0]), "n_segments"),
    ("compactness<0", lambda: SuperpixelSegmenter(compactness=-1).transform(GOOD[0]),
     "compactness"),
    ("backend", lambda: SuperpixelSegmenter(backend="fast-slic").transform(GOOD[0]), "backend"),
    ("max_iter=0", lambda: SuperpixelSegmenter(max_iter=0).transform(GOOD[0]), "max_iter"),
    ("color_bins<0", lambda: SuperpixelDescriptor(color_bins=-1).fit([]), "color_bins"),
    ("texture", lambda: SuperpixelDescriptor(texture="surf").fit([]), "texture"),
    ("n_words=0", lambda: HierarchicalVocabulary(n_words=0).fit(np.zeros((5, 3))), "n_words"),
    ("depth=0", lambda: HierarchicalVocabulary(depth=0).fit(np.zeros((5, 3))), "depth"),
    ("mass=1.5", lambda: _acp().set_params(dictionary__mass=1.5).fit(GOOD, GOOD), "mass"),
    ("mass='all'", lambda: _acp().set_params(dictionary__mass="all").fit(GOOD, GOOD), "mass"),
    ("predictor n_jobs", lambda: _acp(n_jobs="two").fit(GOOD, GOOD), "n_jobs"),
    ("predictor memory", lambda: _acp(memory=3).fit(GOOD, GOOD), "memory"),
    ("SeqSLAM ds=0", lambda: SeqSLAM(ds=0).fit(GOOD), "ds"),
    ("SeqSLAM patch_size=0", lambda: SeqSLAM(patch_size=0).fit(GOOD), "patch_size"),
    ("SeqSLAM vmin<=0", lambda: SeqSLAM(vmin=0).fit(GOOD), "vmin"),
    ("BriefGist size<57", lambda: BriefGist(size=40).fit(GOOD), "size"),
    ("BriefGist color", lambda: BriefGist(color="rgb").fit(GOOD), "color"),
    ("FabMap n_words=1", lambda: FabMap(n_words=1).fit(GOOD), "n_words"),
]


@pytest.mark.parametrize("name, call, param", BAD_PARAMS, ids=[c[0] for c in BAD_PARAMS])
def test_parameters_out_of_range(name, call, param):
    with pytest.raises(InvalidParameterError, match=param):
        call()


def test_model_files(tmp_path, fitted, monkeypatch):
    path = tmp_path / "m.spacp"
    spacp.save(fitted, path)
    import spacp.persistence as persistence

    monkeypatch.setattr(persistence, "__version__", "9.9.0")
    assert spacp.load(path).vocabulary_source_.n_words_ == fitted.vocabulary_source_.n_words_
    monkeypatch.setattr(persistence.fmt, "FORMAT_VERSION", 0)
    with pytest.raises(IncompatibleModelError, match="format version 1.*upgrade spacp"):
        spacp.load(path)
    monkeypatch.undo()
    (tmp_path / "junk.spacp").write_bytes(b"not a model at all")
    with pytest.raises(spacp.ModelFileError, match="junk.spacp"):
        spacp.load(tmp_path / "junk.spacp")
    with pytest.raises(FileNotFoundError, match="missing.spacp"):
        spacp.load(tmp_path / "missing.spacp")
