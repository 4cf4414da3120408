import pickle

import cv2
import joblib
import numpy as np
import pytest
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.utils.estimator_checks import (
    check_get_params_invariance,
    check_no_attributes_set_in_init,
    check_parameters_default_constructible,
    check_set_params,
)

import spacp
from spacp import AppearanceChangePredictor, TranslationDictionary
from spacp.datasets import make_route
from spacp.place_recognition._preprocess import patch_normalise, thumbnail

from helpers import frozen, with_params


def _small(**kw):
    acp = AppearanceChangePredictor(random_state=0, **kw)
    return acp.set_params(segmenter__n_segments=150, vocabulary__n_words=256)


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=48, image_size=(72, 128), conditions=("summer", "winter"),
                      random_state=3)


@pytest.fixture(scope="module")
def fitted(route):
    return _small().fit(route["summer"][:36], route["winter"][:36])


def _lab_mad(a, b):
    la = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2Lab).astype(float)
    lb = cv2.cvtColor(np.ascontiguousarray(b), cv2.COLOR_RGB2Lab).astype(float)
    return np.abs(la - lb).mean()


def _pn_sad(a, b):
    pa = patch_normalise(thumbnail(a, (32, 64))).astype(float)
    pb = patch_normalise(thumbnail(b, (32, 64))).astype(float)
    return np.abs(pa - pb).mean()


def _seams(image, labels):
    """Mean absolute colour step across superpixel boundaries."""
    im = image.astype(float)
    right = labels[:, 1:] != labels[:, :-1]
    down = labels[1:] != labels[:-1]
    steps = np.concatenate([np.abs(im[:, 1:] - im[:, :-1])[right].ravel(),
                            np.abs(im[1:] - im[:-1])[down].ravel()])
    return steps.mean()


def test_prediction_is_closer_to_the_target(route, fitted):
    queries = route["summer"][36:]
    truth = route["winter"][36:]
    full = fitted.predict(queries)
    assert len(full) == 12 and full[0].shape == (72, 128, 3) and full[0].dtype == np.uint8
    direct = np.mean([_lab_mad(q, t) for q, t in zip(queries, truth)])
    predicted = np.mean([_lab_mad(p, t) for p, t in zip(full, truth)])
    assert predicted < 0.6 * direct, (predicted, direct)
    direct_pn = np.mean([_pn_sad(q, t) for q, t in zip(queries, truth)])
    predicted_pn = np.mean([_pn_sad(p, t) for p, t in zip(full, truth)])
    assert predicted_pn < direct_pn, (predicted_pn, direct_pn)


def test_wta_and_full_both_work_and_more_mass_is_smoother(route, fitted):
    queries = list(route["summer"][36:42])
    truth = route["winter"][36:42]
    acp = with_params(fitted)
    seams = {}
    for mass in ("wta", 0.5, 1.0):
        acp.set_params(dictionary__mass=mass)  # honoured after fit
        pred = acp.predict(queries)
        labels = [acp.segmenter_.transform(q).labels for q in queries]
        seams[mass] = np.mean([_seams(p, l) for p, l in zip(pred, labels)])
        assert np.mean([_lab_mad(p, t) for p, t in zip(pred, truth)]) < \
            np.mean([_lab_mad(q, t) for q, t in zip(queries, truth)])
    assert seams[1.0] < seams[0.5] < seams["wta"], seams


def test_word_images_and_inverse(route, fitted):
    q = route["summer"][40]
    words = fitted.word_images(q)
    assert words.shape == q.shape and _lab_mad(words, q) < _lab_mad(fitted.predict(q), q)
    inv = fitted.inverse()
    assert inv.vocabulary_source_ is fitted.vocabulary_target_
    back = inv.predict(route["winter"][40])
    assert _lab_mad(back, q) < _lab_mad(route["winter"][40], q)
    with pytest.raises(ValueError, match="condition"):
        fitted.word_images(q, condition="spring")


def test_dtypes_sizes_and_grey_preserved(fitted, route):
    q = route["summer"][37]
    for image in (q.astype(np.uint16) * 257, q / 255.0, (q / 255.0).astype(np.float32)):
        out = fitted.predict(image)
        assert out.dtype == image.dtype and out.shape == image.shape
    grey = q.mean(axis=2).astype(np.uint8)
    assert fitted.predict(grey).shape == grey.shape
    smaller = fitted.predict(q[:50, :90])
    assert smaller.shape == (50, 90, 3)


def test_deterministic_and_parallel(route):
    X, y = route["summer"][:8], route["winter"][:8]
    a = _small().set_params(vocabulary__n_words=64).fit(X, y)
    b = _small(n_jobs=2).set_params(vocabulary__n_words=64).fit(X, y)
    np.testing.assert_array_equal(a.vocabulary_source_.node_centers_, b.vocabulary_source_.node_centers_)
    assert (a.dictionary_.counts_ != b.dictionary_.counts_).nnz == 0
    for pa, pb in zip(a.predict(route["summer"][8:10]), b.predict(route["summer"][8:10])):
        np.testing.assert_array_equal(pa, pb)


@pytest.mark.parametrize("n_words", [1, 8])
def test_tiny_vocabularies(route, n_words):
    acp = _small().set_params(vocabulary__n_words=n_words, vocabulary__depth=3)
    acp.fit(route["summer"][:4], route["winter"][:4])
    assert acp.vocabulary_source_.n_words_ <= n_words
    pred = acp.predict(route["summer"][5])
    assert pred.shape == (72, 128, 3)
    if n_words == 1:  # one word: every superpixel gets the same mixed patch
        assert len(np.unique(acp._mixed_patches(1.0)[0].reshape(1, -1), axis=0)) == 1


def test_mixed_patches_follow_replaced_parts(route, fitted):
    """The mixed target patches are kept between predictions, but not past a part that
    changed: a dictionary fitted again in place (the same object) or a target vocabulary
    whose patches were replaced predicts what a model built with them predicts."""
    acp = pickle.loads(pickle.dumps(fitted))
    frame = route["summer"][40]
    before = acp.predict(frame)
    np.testing.assert_array_equal(acp.predict(frame), before)  # kept: the same prediction
    # the target patches replaced (every word the colour of another)
    patches = acp.vocabulary_target_.word_patches_
    acp.vocabulary_target_.word_patches_ = np.ascontiguousarray(patches[::-1])
    fresh = pickle.loads(pickle.dumps(acp))  # no kept tables
    replaced = acp.predict(frame)
    np.testing.assert_array_equal(replaced, fresh.predict(frame))
    assert not np.array_equal(replaced, before)
    # the dictionary fitted again, in place, on other word maps (the same object)
    src = acp.vocabulary_source_.transform(acp._describe(list(route["summer"][:6]), "d"))
    dst = acp.vocabulary_target_.transform(acp._describe(list(route["winter"][6:12]), "d"))
    dictionary = acp.dictionary_
    dictionary.fit(src, dst)
    assert acp.dictionary_ is dictionary
    refitted = acp.predict(frame)
    np.testing.assert_array_equal(refitted, pickle.loads(pickle.dumps(acp)).predict(frame))
    assert not np.array_equal(refitted, replaced)


def test_queries_with_words_never_seen_in_training(route, fitted):
    acp = with_params(fitted)
    # a dictionary that saw only two training pairs: most source words are unseen
    src = acp.vocabulary_source_.transform(acp._describe(list(route["summer"][:2]), "d"))
    dst = acp.vocabulary_target_.transform(acp._describe(list(route["winter"][:2]), "d"))
    acp.dictionary_ = TranslationDictionary().fit(
        src, dst, source_centers=acp.vocabulary_source_.cluster_centers_)
    seen = np.asarray(acp.dictionary_.counts_.sum(axis=1)).ravel() > 0
    assert (~seen).sum() > 0
    pred = acp.predict(route["summer"][44])
    assert pred.shape == (72, 128, 3) and pred.std() > 0


def test_input_validation(route):
    acp = _small()
    X = [frozen(f) for f in route["summer"][:3]]
    y = [frozen(f) for f in route["winter"][:3]]
    with pytest.raises(NotFittedError):
        acp.predict(X[0])
    with pytest.raises(ValueError, match="X has 3 images but y has 2"):
        acp.fit(X, y[:2])
    with pytest.raises(ValueError, match=r"pair 1: X\[1\] is 128x72 but y\[1\] is 100x72"):
        acp.fit(X, [y[0], y[1][:, :100], y[2]])
    with pytest.raises(ValueError, match="single image"):
        acp.fit(X[0], y[0])
    with pytest.raises(ValueError, match="image 2 has NaN"):
        acp.fit(X[:2] + [np.full((72, 128, 3), np.nan)], y)
    acp.fit(X, y)
    acp.predict(X)
    for a, b in zip(X, route["summer"][:3]):
        np.testing.assert_array_equal(a, b)  # the caller's arrays are untouched


def test_nested_parameters_of_a_default_predictor():
    acp = AppearanceChangePredictor()
    params = acp.get_params(deep=True)
    for key in ("segmenter__n_segments", "vocabulary__n_words", "dictionary__mass",
                "descriptor__texture"):
        assert key in params
    assert acp.segmenter is None  # __init__ stores parameters untouched
    acp.set_params(segmenter__n_segments=500, dictionary__mass="wta")
    assert acp.segmenter.n_segments == 500 and acp.dictionary.mass == "wta"
    c = clone(acp)
    assert c.get_params()["segmenter__n_segments"] == 500
    assert c.segmenter is not acp.segmenter


def test_sklearn_api_checks():
    name = AppearanceChangePredictor.__name__
    check_no_attributes_set_in_init(name, AppearanceChangePredictor())
    check_parameters_default_constructible(name, AppearanceChangePredictor())
    check_get_params_invariance(name, AppearanceChangePredictor())
    check_set_params(name, AppearanceChangePredictor())


def test_fit_neither_overwrites_parameters_nor_adds_public_attributes(route):
    # scikit-learn's check_estimators_overwrite_params and check_dont_overwrite_parameters,
    # on images instead of a table
    acp = _small()
    before = joblib.hash(acp.get_params(deep=True))
    public_before = {k for k in vars(acp) if not k.startswith("_")}
    acp.fit(route["summer"][:3], route["winter"][:3])
    assert joblib.hash(acp.get_params(deep=True)) == before
    added = {k for k in vars(acp) if not k.startswith("_")} - public_before
    assert all(k.endswith("_") for k in added), added


def test_grid_search_over_nested_parameters(route):
    X, y = list(route["summer"][:12]), list(route["winter"][:12])
    grid = {
        "segmenter__n_segments": [80, 150],
        "vocabulary__n_words": [16, 81],
        "dictionary__mass": [0.5, 1.0],
    }
    search = GridSearchCV(AppearanceChangePredictor(random_state=0), grid,
                          cv=KFold(n_splits=2, shuffle=False), n_jobs=1)
    search.fit(X, y)
    assert len(search.cv_results_["params"]) == 8
    assert 0 < search.best_score_ <= 1
    assert set(search.best_params_) == set(grid)


def test_pickle_and_persistence_round_trips(route, fitted, tmp_path):
    q = route["summer"][45]
    expected = fitted.predict(q)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(fitted)).predict(q), expected)
    joblib.dump(fitted, tmp_path / "m.joblib")
    np.testing.assert_array_equal(joblib.load(tmp_path / "m.joblib").predict(q), expected)
    spacp.save(fitted, tmp_path / "m.spacp")
    np.testing.assert_array_equal(spacp.load(tmp_path / "m.spacp").predict(q), expected)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_one_pass_per_image_validated_once_converted_once(fitted, route, monkeypatch):
    """predict checks every image once (at the public edge) and converts it to float RGB
    and Lab once (shared by segmentation and description), whatever the stages do inside."""
    from spacp import _pixels, _validation

    calls = {"check": 0, "float": 0, "lab": 0}

    def counting(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(_validation, "check_image", counting("check", _validation.check_image))
    monkeypatch.setattr(_pixels, "to_float_rgb", counting("float", _pixels.to_float_rgb))
    monkeypatch.setattr(_pixels, "to_lab", counting("lab", _pixels.to_lab))
    images = list(route["summer"][36:41])
    fitted.predict(images)
    assert calls == {"check": 5, "float": 5, "lab": 5}


def test_the_features_cache_keeps_labels_and_descriptors_not_the_image(route, tmp_path):
    images = list(route["summer"][:4])
    acp = _small(memory=tmp_path).fit(images, list(route["winter"][:4]))
    outputs = list(tmp_path.rglob("output.pkl"))
    assert len(outputs) == 8  # every image of both conditions, once
    for path in outputs:
        labels, descriptors = joblib.load(path)
        assert labels.dtype == np.int32 and labels.shape == images[0].shape[:2]
        assert descriptors.shape == (labels.max() + 1, 159)
    # the cached path gives what the uncached one gives
    cached = acp.predict(images)
    plain = _small().fit(images, list(route["winter"][:4])).predict(images)
    for a, b in zip(cached, plain):
        np.testing.assert_array_equal(a, b)


def test_the_vocabulary_fit_gives_the_training_words_to_the_predictor(fitted, route):
    """The dictionary is counted from the words fit_transform returns: the same as a
    dictionary counted from the word maps that transform gives afterwards."""
    src, dst = route["summer"][:36], route["winter"][:36]
    seg, desc = fitted.segmenter_, fitted.descriptor_
    feats = [spacp.SuperpixelFeatures(s, desc.transform(s)) for s in seg.transform(src)]
    feats_t = [spacp.SuperpixelFeatures(s, desc.transform(s)) for s in seg.transform(dst)]
    counts = TranslationDictionary().fit(fitted.vocabulary_source_.transform(feats),
                                         fitted.vocabulary_target_.transform(feats_t)).counts_
    assert (counts != fitted.dictionary_.counts_).nnz == 0


class _GridSegmenter(BaseEstimator):
    """A segmenter of another kind: square cells of ``size`` pixels."""

    def __init__(self, size=8):
        self.size = size

    def transform(self, image):
        from spacp.types import Segmentation

        h, w = image.shape[:2]
        cols = -(-w // self.size)
        yy, xx = np.indices((h, w))
        return Segmentation.from_labels(image, (yy // self.size) * cols + xx // self.size)


class _MeanColour(BaseEstimator):
    """A descriptor of another kind: the mean RGB of every superpixel."""

    def transform(self, seg):
        rgb = np.asarray(seg.image, float).reshape(-1, 3)
        labels = seg.labels.ravel()
        return np.stack([np.bincount(labels, rgb[:, c], seg.n_segments) / seg.area
                         for c in range(3)], axis=1)


def test_stages_of_another_kind_are_asked_through_their_own_transform(small_route):
    X, y = list(small_route["summer"][:6]), list(small_route["winter"][:6])
    acp = AppearanceChangePredictor(segmenter=_GridSegmenter(10), descriptor=_MeanColour(),
                                    random_state=0).set_params(vocabulary__n_words=9,
                                                               vocabulary__depth=2)
    acp.fit(X, y)
    assert acp.vocabulary_source_.n_features_in_ == 3
    pred = acp.predict(X[0])
    assert pred.shape == X[0].shape
    # the same as the pipeline's steps done by hand with the foreign stages
    from spacp.synthesis import paint

    seg = _GridSegmenter(10).transform(X[0])
    words = acp.vocabulary_source_.predict(_MeanColour().transform(seg).astype(np.float32))
    patches = acp.vocabulary_target_.word_patches_
    mixed = (acp.dictionary_.translation_matrix() @ patches.reshape(len(patches), -1)
             .astype(np.float64)).astype(np.float32).reshape(patches.shape)
    from spacp._pixels import dither_thresholds  # checked against a slow Bayer reference

    painted = np.clip(paint(seg, mixed, words), 0, 1).astype(np.float32)
    t = dither_thresholds(*painted.shape[:2])[:, :, None]
    expected = np.clip(np.floor(painted * np.float32(255) + t), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(pred, expected)

    class Broken(_GridSegmenter):
        def transform(self, image):
            return np.zeros(image.shape[:2], int)

    with pytest.raises(ValueError, match=r"Broken.transform\(image\) must return a Segmentation"):
        AppearanceChangePredictor(segmenter=Broken()).fit(X, y)

    class Short(_MeanColour):
        def transform(self, seg):
            return super().transform(seg)[:-1]

    with pytest.raises(ValueError, match=r"Short.transform\(segmentation\) must return one row"):
        AppearanceChangePredictor(segmenter=_GridSegmenter(10), descriptor=Short()).fit(X, y)
