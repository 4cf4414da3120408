"""A hostile user's review of ``AppearanceChangePredictor.fit`` giving the fitted
vocabularies and dictionaries back their stages' ``n_jobs`` and ``verbose`` (commits
6f070bb, fda1a8c) and of ``bench_seed_lottery.py --phases`` (commit b6872d4): each test says
what went wrong before its fix."""

import numpy as np
import pytest

from spacp import AppearanceChangePredictor, HierarchicalVocabulary, TranslationDictionary

from helpers import load_benchmark, write_frames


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


def test_a_dictionary_without_set_params_is_fitted_as_before(tiny_pairs):
    """Before: ``fit`` ended in ``AttributeError: '_NoSetParams' object has no attribute
    'set_params'`` (giving back n_jobs and verbose called ``set_params()`` on every fitted
    part, with nothing to set); spacp 0.2 fitted it and predicted with it."""
    X, y = tiny_pairs
    for kw in ({}, {"n_jobs": 2, "verbose": 1}):
        acp = _acp(**kw).set_params(dictionary=_NoSetParams()).fit(X, y)
        assert isinstance(acp.dictionary_, _NoSetParams)
        assert acp.predict(X[0]).shape == X[0].shape


class _NoJobs(HierarchicalVocabulary):
    """spacp's vocabulary with parameters of its own: neither n_jobs nor verbose (the
    attributes its parent's __init__ sets are no parameters of it)."""

    def __init__(self, n_words=16, depth=2, random_state=None):
        super().__init__(n_words=n_words, depth=depth, random_state=random_state)


class _NoVerbose(HierarchicalVocabulary):
    def __init__(self, n_words=16, depth=2, n_jobs=None, random_state=None):
        super().__init__(n_words=n_words, depth=depth, n_jobs=n_jobs, random_state=random_state)


class _OwnFit(HierarchicalVocabulary):
    """A vocabulary of another kind (its own fit): the predictor fits it in memory."""

    def _fit(self, X):
        return super()._fit(X)


class _NoJobsDictionary(TranslationDictionary):
    def __init__(self, mass=1.0):
        super().__init__(mass=mass)


@pytest.mark.parametrize("stages, kw", [
    ({"vocabulary": _NoJobs()}, {"n_jobs": 2}),
    ({"vocabulary": _NoJobs()}, {"verbose": 1}),
    ({"vocabulary": _NoVerbose()}, {"verbose": 1}),
    ({"vocabulary": _OwnFit(n_words=16), "dictionary": _NoJobsDictionary()}, {"n_jobs": 2}),
])
def test_stages_without_n_jobs_or_verbose_parameters_are_fitted(tiny_pairs, stages, kw,
                                                                capsys):
    """Before: ``ValueError: Invalid parameter 'n_jobs' for estimator _NoJobs()`` (and
    'verbose' for _NoVerbose): ``fit`` lent the predictor's n_jobs to every stage whose
    ``n_jobs`` attribute was None and its verbose to every vocabulary, through
    ``set_params``, whether they were parameters of the stage or not."""
    X, y = tiny_pairs
    acp = _acp(**kw).set_params(**stages).fit(X, y)
    # the model of spacp's own stages with the same settings
    want = _acp(**kw).set_params(
        vocabulary=HierarchicalVocabulary(n_words=16, depth=acp.vocabulary.depth)).fit(X, y)
    for a, b in zip(acp.predict(X[:2]), want.predict(X[:2])):
        np.testing.assert_array_equal(a, b)
    # and the stages' own are kept
    parts = [v for m in acp._members() for v in m]
    assert all(type(p) is type(stages.get("vocabulary", p)) for p in parts[:2])
    capsys.readouterr()


# ---------------------------------------------------------------- bench_seed_lottery.py

def _phase_key(bench, *phases):
    import argparse
    import json

    a = argparse.Namespace(segments=None, words=None, mass=None, vocabularies=3, pairs=None,
                           still_threshold=None, still_out_of="fit",
                           phases=[bench._phase(p) for p in phases] or None)
    record = {"fold": 0, "seed": 0, "setting": bench._setting(a)}
    return bench._key(json.loads(json.dumps(record)))  # as read back on resume


def test_the_phases_key_does_not_depend_on_their_order():
    """Before: ``--phases 1,0 0,1`` and ``--phases 0,1 1,0`` (the same measurement: every
    phase is scored from the one model) had two resume keys, so a run resumed with the
    phases in another order fitted every (fold, seed) again and left the first run's
    records out of its tables."""
    bench = load_benchmark("bench_seed_lottery")
    assert _phase_key(bench, "1,0", "0,1") == _phase_key(bench, "0,1", "1,0") == \
        _phase_key(bench, "0,1", "1,0", "0,1")
    # a record without phases keeps the key it had before the option existed
    assert _phase_key(bench) != _phase_key(bench, "0,1")
    assert _phase_key(bench)[-1] == "default"


def test_a_run_with_phases_resumes_whatever_their_order(tmp_path, monkeypatch, capsys):
    import json

    from spacp.datasets import make_route

    write_frames(tmp_path, make_route(n_frames=12, image_size=(32, 64),
                                      conditions=("summer", "winter"), random_state=0))
    bench = load_benchmark("bench_seed_lottery")
    calls = []

    def run_one(data, fold, seed, n_jobs, setting=None, rounded=True, masses=None, phases=None):
        calls.append(phases)
        scores = {"direct": 0.5, "database": 0.6, "queries": 0.6, "word_images": 0.6}
        at = {"all": {"database": 0.6, "queries": 0.6}, "moving": {"database": 0.6, "queries": 0.6}}
        return [{"fold": fold, "seed": seed, "setting": {**setting, "mass": m, "painting": x,
                                                         "source_share": y},
                 "n_vocabularies": 3, "dither": {"flat_blocks": 0.0, "all": scores,
                                                 "moving": scores},
                 "phases": {f"{dy},{dx}": at for dy, dx in phases}} for m, x, y in masses]

    monkeypatch.setattr(bench, "run_one", run_one)
    monkeypatch.setattr(bench, "default_neighbors", lambda data: 1)  # the descent's records
    out = tmp_path / "lottery.jsonl"
    argv = ["--data", str(tmp_path), "--folds", "5", "--seeds", "0", "--out", str(out)]
    bench.main(argv + ["--phases", "2,1", "0,3"])
    assert calls == [[[0, 3], [2, 1]]]
    bench.main(argv + ["--phases", "0,3", "2,1", "0,3"])
    assert len(calls) == 1  # resumed
    assert "spread over the phases" in capsys.readouterr().out
    assert len(out.read_text().splitlines()) == 1
    assert json.loads(out.read_text())["setting"]["phases"] == [[0, 3], [2, 1]]
