"""A hostile user's review of ``AppearanceChangePredictor(n_neighbors=k)``,
``HierarchicalVocabulary.kneighbors`` and ``bench_seed_lottery.py --neighbors`` (commit
0b61e51): each test says what went wrong before its fix."""

import json

import numpy as np
import pytest

from spacp import AppearanceChangePredictor
from spacp.datasets import make_route

from helpers import load_benchmark, write_frames


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


def _acp(**params):
    return AppearanceChangePredictor(random_state=0, n_jobs=1, **params).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=6)


def test_the_lottery_keys_a_hard_record_of_a_soft_first_setting_as_hard(route, tmp_path,
                                                                        monkeypatch, capsys):
    """Before: ``--neighbors 3 1`` passed ``run_one`` the first setting (``n_neighbors``
    3) and ``run_one`` spread it into every record's setting, overriding the count only
    where it was above 1: the hard record (predicted with ``n_neighbors=1``) said 3 in its
    setting, so it took the soft record's resume key (the table showed one of the two)
    and a resumed run never found the hard one: it fitted every (fold, seed) again."""
    import spacp.experiments as experiments

    bench = load_benchmark("bench_seed_lottery")
    S, W = list(route["summer"]), list(route["winter"])
    write_frames(tmp_path, route)
    monkeypatch.setattr(bench, "load_fold", lambda data, fold: (
        S, W, np.arange(6), np.arange(6, 8), np.arange(2)))
    fits = []

    def default_predictor(shape, n, random_state=None, n_jobs=None):
        fits.append(n)
        return _acp()

    monkeypatch.setattr(experiments, "default_predictor", default_predictor)
    monkeypatch.setattr(experiments, "compare_ways", lambda *a, **k: (
        [{"input": i, "translate": w, "max_f": 0.5} for i in ("real", "predicted",
         "word images") for w in ("database", "queries")], None))
    monkeypatch.setattr(experiments, "seqslam_matchers", lambda ds: None)
    out = tmp_path / "lottery.jsonl"
    argv = ["--data", str(tmp_path), "--folds", "2", "--seeds", "0", "--vocabularies", "1",
            "--no-rounded", "--out", str(out), "--neighbors", "3", "1"]
    bench.main(argv)
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["n_neighbors"], r["setting"].get("n_neighbors")) for r in records] == \
        [(3, 3), (1, None)]
    assert len({bench._key(r) for r in records}) == 2
    bench.main(argv)
    assert len(fits) == 1  # resumed: both records found
    assert len(out.read_text().splitlines()) == 2
    capsys.readouterr()
