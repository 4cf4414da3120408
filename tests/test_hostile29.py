"""A hostile user's review of ``AppearanceChangePredictor(source_share=s)`` (commit
4088325): each test says what went wrong before its fix."""

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import AppearanceChangePredictor
from spacp.datasets import make_route

from helpers import load_benchmark, with_params


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


def _acp(**params):
    return AppearanceChangePredictor(random_state=0, n_jobs=1, **params).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8)


@pytest.fixture(scope="module")
def fitted(route):
    return _acp().fit(list(route["summer"]), list(route["winter"]))


@pytest.mark.parametrize("flag", [True, False])
def test_a_bool_share_is_refused(route, fitted, flag, tmp_path):
    """Before: ``source_share=True`` (a switch "mix the source in", as a user may read
    it) was taken as the number 1 and silently painted the word images (``False`` as 0);
    ``save`` wrote ``"source_share": true`` into the model file, ``load`` read it back and
    ``spacp info`` printed ``source_share=True``. A bool is refused now, as nan and "0.5"
    are, by ``fit``, ``predict``, ``save`` and ``load``; the numbers 0 and 1 still pass."""
    from test_model_format import tampered

    S, W = list(route["summer"]), list(route["winter"])
    acp = with_params(fitted, source_share=flag)
    with pytest.raises(InvalidParameterError, match=f"'source_share' parameter.*Got {flag}"):
        acp.predict(S[0])
    with pytest.raises(InvalidParameterError, match="'source_share' parameter"):
        _acp(source_share=flag).fit(S, W)
    with pytest.raises(ValueError, match="source_share.*Nothing was written"):
        spacp.save(acp, tmp_path / "flag.spacp")
    assert not (tmp_path / "flag.spacp").exists()
    assert acp.source_share is flag  # the user's value, untouched
    path = spacp.save(with_params(fitted, source_share=1.0), tmp_path / "m.spacp")

    def edit(manifest, arrays):
        manifest["model"]["params"]["source_share"] = flag

    with pytest.raises(spacp.ModelFileError, match="'source_share' parameter"):
        spacp.load(tampered(path, tmp_path / "edited.spacp", edit))
    for number in (0, 1, np.int64(1), np.float32(0.5)):
        with_params(fitted, source_share=number).predict(S[0])


def test_an_experiments_report_names_the_share(route):
    """Before: ``predictor_info`` (the ``predictor`` of every experiment's ``info`` and of
    the demo's results.json) kept ``painting``, ``dither`` and ``n_vocabularies`` but left
    ``source_share`` out (it keeps other parameters only when nested, ``a__b``): ``spacp
    experiment --source-share 0.5`` and ``spacp demo --source-share 0.5`` wrote reports
    that could not be told from share 0's."""
    from spacp.experiments import ExperimentRun
    from spacp.experiments._protocol import predictor_info

    assert predictor_info(_acp(source_share=0.5))["source_share"] == 0.5
    assert predictor_info(_acp())["source_share"] == 0.0
    run = ExperimentRun(route, "summer", "winter", 4, 0, {"source_share": 0.25})
    assert run.info()["predictor"]["source_share"] == 0.25


def test_the_benchmarks_run_one_scores_every_share_of_mass_painting_pairs(route, monkeypatch):
    """Before: ``run_one(..., masses=[(mass, painting)], shares=[0.25])`` (its docstring:
    ``masses`` may hold (mass, painting) pairs; ``shares``, every combination) gave every
    pair the share None, 0, and scored it once: the records it returned said share 0 (their
    resume key too) for what was asked at 0.25."""
    import spacp.experiments as experiments

    bench = load_benchmark("bench_seed_lottery")
    S, W = list(route["summer"]), list(route["winter"])
    monkeypatch.setattr(bench, "load_fold", lambda data, fold: (
        S, W, np.arange(6), np.arange(6, 8), np.arange(2)))
    monkeypatch.setattr(experiments, "default_predictor",
                        lambda shape, n, random_state=None, n_jobs=None: _acp())
    seen = []

    def compare_ways(matchers, queries, database, predicted, words, names=None):
        seen.append(predicted[0].copy())
        return [{"input": i, "translate": w, "max_f": 0.5} for i in ("real", "predicted",
                "word images") for w in ("database", "queries")], None

    monkeypatch.setattr(experiments, "compare_ways", compare_ways)
    monkeypatch.setattr(experiments, "seqslam_matchers", lambda ds: None)
    records = bench.run_one("unused", 0, 0, 1, {}, rounded=False,
                            masses=[(None, None), (0.5, None)], shares=[0.25, 0.0])
    got = [(r["setting"]["mass"], r["setting"]["source_share"], r["source_share"])
           for r in records]
    assert got == [(None, 0.25, 0.25), (None, None, 0.0), (0.5, 0.25, 0.25),
                   (0.5, None, 0.0)]
    # the share is the key's last but one: the still threshold (830db6e) came after it
    assert {bench._key(r)[-2] for r in records} == {0.25, None}
    assert {bench._key(r)[-1] for r in records} == {"default"}
    # triples keep their own share
    records = bench.run_one("unused", 0, 0, 1, {}, rounded=False,
                            masses=[(None, None, 0.5)], shares=[0.25])
    assert [r["setting"]["source_share"] for r in records] == [0.5]
