"""A hostile user's review of ``AppearanceChangePredictor.fit`` giving the fitted
vocabularies and dictionaries back their stages' ``n_jobs`` and ``verbose`` (commits
6f070bb, fda1a8c) and of ``bench_seed_lottery.py --phases`` (commit b6872d4): each test says
what went wrong before its fix."""

import pytest

from spacp import AppearanceChangePredictor, TranslationDictionary


@pytest.fixture(scope="module")
def pairs():
    from spacp.datasets import make_route

    route = make_route(n_frames=12, image_size=(40, 71), random_state=0)
    return list(route["summer"][:10]), list(route["winter"][:10])


def _acp(**kw):
    return AppearanceChangePredictor(random_state=0, **kw).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16)


class _NoSetParams:
    """A dictionary of its own that scikit-learn's ``clone`` takes (``get_params``), with
    no ``set_params``, no ``n_jobs`` and no ``verbose``: spacp's dictionary inside."""

    def __init__(self, mass=1.0):
        self.mass = mass

    def get_params(self, deep=True):
        return {"mass": self.mass}

    def fit(self, *args, **kwargs):
        self.fitted_ = TranslationDictionary(mass=self.mass).fit(*args, **kwargs)
        return self

    def translation_matrix(self, mass=None):
        return self.fitted_.translation_matrix(mass)

    def effective_mass(self, mass=None):
        return self.fitted_.effective_mass(mass)


def test_a_dictionary_without_set_params_is_fitted_as_before(pairs):
    """Before: ``fit`` ended in ``AttributeError: '_NoSetParams' object has no attribute
    'set_params'`` (giving back n_jobs and verbose called ``set_params()`` on every fitted
    part, with nothing to set); spacp 0.2 fitted it and predicted with it."""
    X, y = pairs
    for kw in ({}, {"n_jobs": 2, "verbose": 1}):
        acp = _acp(**kw).set_params(dictionary=_NoSetParams()).fit(X, y)
        assert isinstance(acp.dictionary_, _NoSetParams)
        assert acp.predict(X[0]).shape == X[0].shape
