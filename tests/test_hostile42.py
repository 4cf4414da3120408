"""A hostile user's review of ``AppearanceChangePredictor(n_neighbors=k)``,
``HierarchicalVocabulary.kneighbors`` and ``bench_seed_lottery.py --neighbors`` (commit
0b61e51): each test says what went wrong before its fix."""

import json

import numpy as np
import pytest
import test_aligned_painting as _aligned
from test_soft_assignment import _brute

from helpers import load_benchmark, write_frames

# the aligned painting's tests' route and tiny predictor (20 superpixels, 8 words, 6 x 6
# patches)
route, _acp = _aligned.route, _aligned._acp  # route: a fixture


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
    assert "3 neighbours" in capsys.readouterr().out


@pytest.mark.parametrize("k", [1, 4, 5, 29, 30, 31])
def test_kneighbors_breaks_ties_at_the_kth_word_towards_the_lower_words(k):
    """Before: the ``k`` nearest were picked by ``argpartition``, which keeps any of the
    words tied at the ``k``-th distance, and only then sorted: words equally near as the
    ``k``-th were not the lower ones the docstring promises ("Equal distances: the lower
    word first"), e.g. words 27 and 29 for 20 and 22 among thirty copies of a centre."""
    from spacp.vocabulary import _nearest_words

    rng = np.random.default_rng(0)
    C = np.repeat(rng.random((3, 5)).astype(np.float32), 30, axis=0)[rng.permutation(90)]
    X = np.concatenate([rng.random((40, 5)), C[:5]]).astype(np.float32)
    dist, words = _nearest_words(X, C, k)
    ref_d, ref_w = _brute(X, C, k)
    np.testing.assert_array_equal(words, ref_w)
    np.testing.assert_allclose(dist, ref_d, rtol=0, atol=1e-12)


def test_kneighbors_holds_a_bounded_block_whatever_the_count_asked_for():
    """Before: a block was 256 descriptors whatever ``n_neighbors``: its exact distances
    were computed from a (256, n_neighbors, d) float64 array of differences (and its
    square), 256 x 10,000 x 159 x 8 bytes = 3.3 GB for every word of a default 10,000-word
    vocabulary, whatever the handful of descriptors asked about; and every descriptor was
    copied to float64 at once (254 MB for 200,000 of them)."""
    import tracemalloc

    from spacp.vocabulary import _nearest_words

    rng = np.random.default_rng(0)
    C = rng.random((1000, 32)).astype(np.float32)
    X = rng.random((300, 32)).astype(np.float32)
    tracemalloc.start()
    try:
        dist, words = _nearest_words(X, C, 1000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    out = dist.nbytes + words.nbytes  # 3.6 MB
    assert peak < out + 48 * 2 ** 20, peak  # before: 200 MB
    np.testing.assert_array_equal(words[:20], _brute(X[:20], C, 1000)[1])


def test_spacp_info_says_a_model_paints_a_soft_assignment(route, tmp_path, capsys):
    """Before: ``spacp info``'s line of the settings a model's predictions use named the
    mass, dither, members, painting and source share, not ``n_neighbors``: a file that
    paints every superpixel from its 3 nearest words read as the paper's hard words."""
    import spacp
    from spacp.cli import main

    fitted = _acp().fit(list(route["summer"]), list(route["winter"]))
    hard = spacp.save(fitted, tmp_path / "hard.spacp")
    soft = spacp.save(fitted.set_params(n_neighbors=3), tmp_path / "soft.spacp")
    assert main(["info", str(soft)]) == 0
    assert capsys.readouterr().out.endswith(
        "1 member, painting='translation', n_neighbors=3\n")
    assert main(["info", str(hard)]) == 0
    assert capsys.readouterr().out.endswith("1 member, painting='translation'\n")
