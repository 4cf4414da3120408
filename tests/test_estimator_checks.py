"""scikit-learn's estimator checks for every spacp estimator.

- :class:`HierarchicalVocabulary` takes 2-D descriptor arrays as ``KMeans`` does and passes
  scikit-learn's whole suite (tests/test_vocabulary.py, ``parametrize_with_checks``).
- :class:`ChowLiuTree` takes 2-D *binary* observations: it runs the whole suite too, with
  the checks that feed it continuous values listed below, each with its reason (scikit-
  learn's own ``expected_failed_checks``, so that a listed check that starts passing, or an
  unlisted one that fails, is seen).
- The image estimators (segmenter, descriptor, predictor, matchers) and the dictionary take
  images, segmentations or word maps, not tables: scikit-learn's data checks do not apply
  (they generate numeric tables). Every API check that needs no data runs on each of them,
  and the data checks that make sense on images run below in their image form.
"""

import pickle

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.utils import estimator_checks as ec
from sklearn.utils.estimator_checks import parametrize_with_checks

from spacp import (
    AppearanceChangePredictor,
    HierarchicalVocabulary,
    SuperpixelDescriptor,
    SuperpixelSegmenter,
    TranslationDictionary,
)
from spacp.datasets import make_route
from spacp.place_recognition import BriefGist, FabMap, OnlineSeqSLAM, SeqSLAM
from spacp.place_recognition.fabmap import ChowLiuTree

_CONTINUOUS = ("its input is binary observations (word present or not); the check fits it "
               "on continuous values, which it refuses with an error naming the value")
CHOW_LIU_LEFT_OUT = {name: _CONTINUOUS for name in (
    "check_fit_score_takes_y", "check_estimators_overwrite_params",
    "check_dont_overwrite_parameters", "check_estimators_fit_returns_self",
    "check_readonly_memmap_input", "check_n_features_in_after_fitting",
    "check_positive_only_tag_during_fit", "check_estimators_dtypes", "check_dtype_object",
    "check_pipeline_consistency", "check_estimators_pickle", "check_f_contiguous_array_estimator",
    "check_methods_sample_order_invariance", "check_methods_subset_invariance",
    "check_dict_unchanged", "check_fit_idempotent", "check_fit_check_is_fitted",
    "check_n_features_in", "check_fit2d_predict1d", "check_estimators_nan_inf",
    "check_fit2d_1feature",
)}


@parametrize_with_checks([ChowLiuTree()], expected_failed_checks=lambda e: CHOW_LIU_LEFT_OUT)
def test_chow_liu_tree_passes_scikit_learn_checks(estimator, check):
    check(estimator)


def test_chow_liu_tree_on_binary_data_behaves_as_the_left_out_checks_ask():
    """What the checks left out above test, on the binary data the tree takes: fit returns
    self, is idempotent, keeps its parameters and its input, and pickles."""
    rng = np.random.default_rng(0)
    Z = rng.random((40, 12)) < 0.3
    Z[:, 1] = Z[:, 0]  # a dependency for the tree to find
    frozen = Z.copy()
    tree = ChowLiuTree()
    params = tree.get_params()
    assert tree.fit(Z) is tree
    np.testing.assert_array_equal(Z, frozen)
    assert tree.get_params() == params
    again = clone(tree).fit(Z)
    np.testing.assert_array_equal(again.parent_, tree.parent_)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(tree)).p_given_parent_,
                                  tree.p_given_parent_)
    assert {tuple(e) for e in tree.edges()} & {(0, 1), (1, 0)}
    for bad in (np.full((3, 4), np.nan), rng.random((5, 3)), np.zeros((1, 3))):
        with pytest.raises(ValueError):
            ChowLiuTree().fit(bad)


IMAGE_ESTIMATORS = [
    SuperpixelSegmenter(n_segments=30), SuperpixelDescriptor(), TranslationDictionary(),
    AppearanceChangePredictor(random_state=0), SeqSLAM(ds=4), BriefGist(), FabMap(random_state=0),
    OnlineSeqSLAM(ds=4),
]
#: scikit-learn's checks that need no data: the estimator API itself
API_CHECKS = (
    "check_no_attributes_set_in_init", "check_parameters_default_constructible",
    "check_get_params_invariance", "check_set_params", "check_estimator_cloneable",
    "check_estimator_repr", "check_do_not_raise_errors_in_init_or_set_params",
    "check_mixin_order", "check_valid_tag_types", "check_estimator_tags_renamed",
)
#: scikit-learn's data checks, and why each runs here in its image form or not at all
IMAGE_FORMS = {
    "check_estimators_overwrite_params": "test_fit_keeps_the_parameters_and_the_input",
    "check_dont_overwrite_parameters": "test_fit_keeps_the_parameters_and_the_input",
    "check_estimators_fit_returns_self": "test_fit_keeps_the_parameters_and_the_input",
    "check_fit_idempotent": "test_fit_is_idempotent_and_pickles",
    "check_estimators_pickle": "test_fit_is_idempotent_and_pickles",
    "check_dict_unchanged": "test_transform_changes_nothing_in_the_estimator",
    "check_fit_check_is_fitted": "test_unfitted_estimators_say_so",
    "check_methods_sample_order_invariance": "test_transform_is_per_image",
    "check_methods_subset_invariance": "test_transform_is_per_image",
    "check_estimators_unfitted": "test_unfitted_estimators_say_so",
    "check_transformers_unfitted": "test_unfitted_estimators_say_so",
    "check_estimators_empty_data_messages": "tests/test_bad_input.py (empty collections)",
    "check_estimators_nan_inf": "tests/test_bad_input.py (NaN and inf pixels)",
    "check_complex_data": "tests/test_fuzz.py (complex arrays to every entry point)",
    "check_dtype_object": "tests/test_fuzz.py (object arrays to every entry point)",
}
LEFT_OUT = {
    "check_n_features_in": "images have no feature count: each may have its own size",
    "check_n_features_in_after_fitting": "the same: no feature count",
    "check_fit2d_1sample": "a table of one row; one image is a valid input",
    "check_fit2d_1feature": "a table of one column: no image form",
    "check_fit2d_predict1d": "1-D tables: an image is 2-D or 3-D by definition",
    "check_estimator_sparse_array": "sparse tables: images are dense",
    "check_estimator_sparse_matrix": "sparse tables: images are dense",
    "check_estimator_sparse_tag": "sparse tables: images are dense",
    "check_estimators_dtypes": "float32 / int tables: image dtypes are checked in test_bad_input",
    "check_positive_only_tag_during_fit": "negative tables: pixels are never negative",
    "check_readonly_memmap_input": "read-only inputs: tests/helpers.frozen is used throughout",
    "check_f_contiguous_array_estimator": "Fortran tables: tests/test_fuzz.py feeds non-C images",
    "check_pipeline_consistency": "tests/test_predictor.py runs the predictor in a Pipeline",
    "check_fit_score_takes_y": "only the predictor has score(X, y); test_predictor tests it",
    "check_array_api_input": "array API namespaces (CuPy, torch): spacp computes on NumPy",
    "check_fit1d": "1-D tables: an image is 2-D or 3-D by definition",
    "check_transformer_data_not_an_array": "list-like tables: lists of images are the usual "
                                           "input of every image estimator, tested throughout",
    "check_transformer_general": "fit_transform against fit then transform: the segmenter and "
                                 "descriptor are stateless (TransformerMixin's fit_transform)",
    "check_transformer_n_iter": "no iterative solver in the image estimators",
}


def _name(estimator):
    return type(estimator).__name__


@pytest.mark.parametrize("estimator", IMAGE_ESTIMATORS, ids=_name)
@pytest.mark.parametrize("check", API_CHECKS)
def test_image_estimators_pass_scikit_learn_api_checks(estimator, check):
    getattr(ec, check)(_name(estimator), clone(estimator))


def test_every_data_check_is_run_in_image_form_or_left_out_with_a_reason():
    """The lists above cover every check scikit-learn runs on a 2-D estimator, so a check
    added by a new scikit-learn version is seen here."""
    names = {r["check_name"] for r in ec.check_estimator(
        HierarchicalVocabulary(n_words=4, depth=1, random_state=0), on_fail=None, on_skip=None)}
    covered = set(API_CHECKS) | set(IMAGE_FORMS) | set(LEFT_OUT)
    missing = names - covered
    assert not missing, f"scikit-learn checks neither run nor explained: {sorted(missing)}"
    assert all(reason for reason in LEFT_OUT.values())




@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=12, image_size=(40, 71), conditions=("summer", "winter"),
                      random_state=0)


def _fitted_cases(route):
    """(estimator, fit arguments, a method and its input) for every image estimator."""
    summer, winter = list(route["summer"]), list(route["winter"])
    segs = SuperpixelSegmenter(n_segments=30).transform(summer[:4])
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=30, vocabulary__n_words=9)
    return [
        (SuperpixelSegmenter(n_segments=30), (summer[:4],), "transform", summer[4:8]),
        (SuperpixelDescriptor(), (segs,), "transform", segs),
        (acp, (summer[:6], winter[:6]), "predict", summer[6:10]),
        (SeqSLAM(ds=4), (winter,), "decision_function", summer),
        (BriefGist(), (winter,), "decision_function", summer),
        (FabMap(random_state=0), (winter,), "decision_function", summer),
    ]


def _output(value):
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, list):
        return [_output(v) for v in value]
    return (value.labels if hasattr(value, "labels") else value)


def _same(a, b):
    a, b = _output(a), _output(b)
    if isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_fit_keeps_the_parameters_and_the_input(route):
    for estimator, args, _, _ in _fitted_cases(route):
        before = joblib.hash(estimator.get_params(deep=True))
        inputs = joblib.hash(args)
        assert estimator.fit(*args) is estimator, _name(estimator)
        assert joblib.hash(estimator.get_params(deep=True)) == before, _name(estimator)
        assert joblib.hash(args) == inputs, _name(estimator)


def test_fit_is_idempotent_and_pickles(route):
    for estimator, args, method, X in _fitted_cases(route):
        first = getattr(clone(estimator).fit(*args), method)(X)
        fitted = estimator.fit(*args).fit(*args)
        _same(getattr(fitted, method)(X), first)
        _same(getattr(pickle.loads(pickle.dumps(fitted)), method)(X), first)


def test_transform_changes_nothing_in_the_estimator(route):
    for estimator, args, method, X in _fitted_cases(route):
        estimator.fit(*args)
        before = joblib.hash({k: v for k, v in vars(estimator).items()
                              if not k.startswith("_")})
        getattr(estimator, method)(X)
        after = joblib.hash({k: v for k, v in vars(estimator).items() if not k.startswith("_")})
        assert after == before, _name(estimator)


def test_unfitted_estimators_say_so(route):
    summer = list(route["summer"][:4])
    for estimator, method in ((AppearanceChangePredictor(), "predict"),
                              (SeqSLAM(ds=4), "decision_function"),
                              (BriefGist(), "decision_function"), (FabMap(), "decision_function"),
                              (TranslationDictionary(), "translation_matrix")):
        with pytest.raises(NotFittedError):
            getattr(estimator, method)(summer) if method != "translation_matrix" else \
                estimator.translation_matrix()


def test_transform_is_per_image(route):
    """What the sample-order and subset invariance checks ask, for images: an image's
    output does not depend on the other images passed with it, nor on their order."""
    for estimator, args, method, X in _fitted_cases(route):
        if isinstance(estimator, SeqSLAM):
            continue  # a sequence matcher: a query's score depends on its neighbours
        if method == "decision_function":  # a row per query: the same check on rows
            estimator.fit(*args)
            full = estimator.decision_function(X)
            np.testing.assert_array_equal(estimator.decision_function(X[::-1]), full[::-1])
            continue
        estimator.fit(*args)
        full = getattr(estimator, method)(X)
        _same(getattr(estimator, method)(X[::-1]), full[::-1])
        _same(getattr(estimator, method)(X[1:3]), full[1:3])
