"""A hostile user's review of predictions quantising with the vocabulary stage's
``n_jobs`` whatever a fitted vocabulary carries (commit 7eae847): each test says what went
wrong before its fix."""

import threading

import numpy as np
from joblib import parallel_config

from spacp import AppearanceChangePredictor, HierarchicalVocabulary


def _acp(**kw):
    return AppearanceChangePredictor(random_state=0, **kw).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16)


def test_a_class_for_the_vocabulary_stage_after_fit_predicts_as_before(tiny_pairs):
    """Before: ``TypeError: BaseEstimator.get_params() missing 1 required positional
    argument: 'self'``: predict read the stage's n_jobs through ``get_params`` of the
    class (which ``get_params`` and the stages' validation pass over as no estimator);
    before 7eae847 predict did not read the stage and painted as fitted."""
    X, y = tiny_pairs
    acp = _acp().fit(X[:6], y[:6])
    want = acp.predict(X[6:8])
    acp.set_params(vocabulary=HierarchicalVocabulary)
    for got, expected in zip(acp.predict(X[6:8]), want):
        np.testing.assert_array_equal(got, expected)


def test_the_streamed_fit_s_workers_quantise_with_the_stage_s_n_jobs(monkeypatch):
    """Before: pass 2 of the streamed fit quantised every image in the workers with the
    n_jobs fit lends the vocabularies for building them (the predictor's: 2 threads in
    each of 2 threading workers, every core in every Dask worker with n_jobs=-1), the
    oversubscription predictions no longer have; the trees are still built on the
    predictor's cores, and the model does not change."""
    import spacp.vocabulary as vocabulary
    from spacp.datasets import make_route

    route = make_route(n_frames=36, image_size=(40, 71), random_state=0)
    X, y = list(route["summer"]), list(route["winter"])  # 36 pairs: two pass-2 tasks
    serial = _acp(n_jobs=1).fit(X, y)
    real = vocabulary.n_threads
    in_workers, in_fit = [], []

    def spy(n):
        main = threading.current_thread() is threading.main_thread()
        (in_fit if main else in_workers).append(n)
        return real(n)

    monkeypatch.setattr(vocabulary, "n_threads", spy)
    with parallel_config(backend="threading"):
        model = _acp(n_jobs=2).fit(X, y)
    assert in_workers and set(in_workers) == {None}
    assert set(in_fit) == {2}  # the k-means levels on the predictor's cores
    for a, b in ((model.vocabulary_source_, serial.vocabulary_source_),
                 (model.vocabulary_target_, serial.vocabulary_target_)):
        np.testing.assert_array_equal(a.word_patches_, b.word_patches_)
        np.testing.assert_array_equal(a.word_counts_, b.word_counts_)
    assert (model.dictionary_.counts_ != serial.dictionary_.counts_).nnz == 0
    np.testing.assert_array_equal(model.aligned_patches_, serial.aligned_patches_)
    in_workers.clear()
    with parallel_config(backend="threading"):
        _acp(n_jobs=2).set_params(vocabulary__n_jobs=1).fit(X, y)
    assert in_workers and set(in_workers) == {1}
