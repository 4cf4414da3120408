"""A hostile user's review of predictions quantising with the vocabulary stage's
``n_jobs`` whatever a fitted vocabulary carries (commit 7eae847): each test says what went
wrong before its fix."""

import numpy as np
import pytest

from spacp import AppearanceChangePredictor, HierarchicalVocabulary


@pytest.fixture(scope="module")
def pairs():
    from spacp.datasets import make_route

    route = make_route(n_frames=12, image_size=(40, 71), random_state=0)
    return list(route["summer"][:10]), list(route["winter"][:10])


def _acp(**kw):
    return AppearanceChangePredictor(random_state=0, **kw).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16)


def test_a_class_for_the_vocabulary_stage_after_fit_predicts_as_before(pairs):
    """Before: ``TypeError: BaseEstimator.get_params() missing 1 required positional
    argument: 'self'``: predict read the stage's n_jobs through ``get_params`` of the
    class (which ``get_params`` and the stages' validation pass over as no estimator);
    before 7eae847 predict did not read the stage and painted as fitted."""
    X, y = pairs
    acp = _acp().fit(X[:6], y[:6])
    want = acp.predict(X[6:8])
    acp.set_params(vocabulary=HierarchicalVocabulary)
    for got, expected in zip(acp.predict(X[6:8]), want):
        np.testing.assert_array_equal(got, expected)
