"""A hostile user's review of commit c9e1ba5: ``AppearanceChangePredictor(n_neighbors=k)``
with members of fewer than ``k`` words, the soft mix gathered a block of superpixels at a
time, and ``n_vocabularies`` refusing bools: each test says what went wrong before its
fix."""

import json

import numpy as np
import pytest
import test_aligned_painting as _aligned
from sklearn.neighbors import NearestNeighbors

import spacp
from spacp import AppearanceChangePredictor, HierarchicalVocabulary

from helpers import with_params

# the aligned painting's tests' route (8 frames of 32 x 48) and tiny predictor
route, _acp = _aligned.route, _aligned._acp  # route: a fixture


class _OwnCount(HierarchicalVocabulary):
    """A vocabulary of one's own: it keeps its count of words under a name of its own (no
    ``n_words_`` once fitted) and searches with scikit-learn's ``NearestNeighbors``, which
    refuses more neighbours than it holds words."""

    def fit_transform(self, X, y=None):
        maps = super().fit_transform(X, y)
        self.n_clusters_ = self.__dict__.pop("n_words_")
        return maps

    def kneighbors(self, X, n_neighbors=5):
        D, _ = self._split(X, reset=False)
        return NearestNeighbors(n_neighbors=n_neighbors).fit(self.cluster_centers_).kneighbors(D)


def test_a_vocabulary_without_n_words_and_fewer_words_than_k_mixes_all_of_them(route):
    """Before: ``ValueError: Expected n_neighbors <= n_samples_fit, but n_neighbors = 9,
    n_samples_fit = 4``: the count a member mixes was cut to its words only where the
    vocabulary had an integer ``n_words_``; any other vocabulary was asked for all
    ``n_neighbors`` words, though the docstring and docs/sp_acp.md say a member of fewer
    words mixes all of them. The rows of the table a member paints from (one a word)
    count them now."""
    acp = _acp(n_vocabularies=2).set_params(
        vocabulary=_OwnCount(n_words=4, depth=1, patch_size=_aligned.P)).fit(
        list(route["summer"]), list(route["winter"]))
    members = acp._members()
    assert not any(hasattr(v, "n_words_") for m in members for v in m[:2])
    n = {v.n_clusters_ for m in members for v in m[:2]}
    assert n == {4}
    queries = list(route["summer"][:2])
    for draw in ("predict", "word_images"):
        every = getattr(with_params(acp, n_neighbors=4), draw)(queries)
        for k in (5, 9, 64):
            for a, b in zip(getattr(with_params(acp, n_neighbors=k), draw)(queries), every):
                np.testing.assert_array_equal(a, b)


def test_the_command_line_predicts_a_model_of_fewer_words_than_neighbors_with_all(
        cli_route, tmp_path):
    """Before: docs/cli.md said ``spacp predict --neighbors K`` refused a count above a
    model's words (before ``OUT_DIR`` was made), which c9e1ba5 stopped doing: a member of
    fewer words than ``K`` mixes all of them. What the page says now, through the
    command line: a two-word fit (``--n-words 2``) predicted with ``--neighbors 9`` is
    its prediction with ``--neighbors 2``."""
    from pathlib import Path

    from spacp.cli import main
    from spacp.datasets import load_sequence

    model = tmp_path / "tiny.spacp"
    assert main(["fit", "--source", str(cli_route / "spring"), "--target",
                 str(cli_route / "winter"), "-o", str(model), "--n-superpixels", "20",
                 "--n-words", "2", "--vocabularies", "2", "--quiet"]) == 0
    assert {m[0].n_words_ for m in spacp.load(model)._members()} == {2}
    out = {}
    for k in ("2", "9", "64"):
        out[k] = tmp_path / f"k{k}"
        assert main(["predict", str(model), str(cli_route / "spring"), str(out[k]),
                     "--neighbors", k, "--quiet"]) == 0
    for k in ("9", "64"):
        for a, b in zip(load_sequence(out[k]), load_sequence(out["2"]), strict=True):
            np.testing.assert_array_equal(a, b)
    page = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    assert "a count above a model's words is refused" not in page


@pytest.mark.parametrize("bad", [True, False, 2.0, 0, 65])
def test_a_model_file_whose_n_vocabularies_is_a_bool_is_refused_naming_it(route, tmp_path,
                                                                         bad):
    """Before: docs/model-format.md did not say what ``load`` does with an
    ``n_vocabularies`` that is no count, and c9e1ba5 tested the bool only at ``fit``:
    a file holding ``true`` (the predictor before c9e1ba5 took ``True`` as one member,
    fitted it and saved it) is refused by ``load`` naming the parameter, as the page now
    says, and ``save`` writes no such file."""
    from test_model_format import tampered

    acp = _acp().fit(list(route["summer"][:3]), list(route["winter"][:3]))
    path = spacp.save(acp, tmp_path / "m.spacp")

    def edit(manifest, arrays):
        manifest["model"]["params"]["n_vocabularies"] = bad

    with pytest.raises(spacp.ModelFileError, match="n_vocabularies"):
        spacp.load(tampered(path, tmp_path / "bad.spacp", edit))
    with pytest.raises(ValueError, match="n_vocabularies"):
        spacp.save(with_params(acp, n_vocabularies=bad), tmp_path / "never.spacp")
    assert not (tmp_path / "never.spacp").exists()
    assert spacp.load(path).n_vocabularies == 1


def test_reports_name_the_soft_assignments_count():
    """Before: ``predictor_info`` (the ``predictor`` of every experiment's ``info`` and of
    the demo's ``results.json``) left ``n_neighbors`` out, so a report of a soft assignment
    read as one of the descent."""
    from spacp.experiments._protocol import predictor_info

    assert predictor_info(AppearanceChangePredictor(n_neighbors=9))["n_neighbors"] == 9
    assert predictor_info(AppearanceChangePredictor())["n_neighbors"] == 1
    assert type(predictor_info(AppearanceChangePredictor(n_neighbors=np.int64(3)))
                ["n_neighbors"]) is int


def test_bench_real_data_scores_every_count_from_one_fit_and_keeps_them_apart(
        monkeypatch, tmp_path):
    """``bench_real_data.py --neighbors 1 9``: one fit scored with each count, the records
    keyed (and resumed) apart, the table and the plot a row and a line a count, and the
    records written before the option read as the descent's."""
    from helpers import load_benchmark

    bench = load_benchmark("bench_real_data")
    fits = []

    def fake_run_one(data, half, n_segments, n_words, masses, seed, frames, members,
                     threshold, neighbors, paintings=("translation",)):
        fits.append((half, seed, tuple(neighbors)))
        s = {"max_f": 0.5, "vs_best_direct": 0.0, "vs_word_images": 0.0, "vs_blur": 0.0}
        return [{"half": half, "n_segments": n_segments, "n_words": n_words, "mass": m,
                 "seed": seed, "n_vocabularies": members, "still_threshold": threshold,
                 "n_neighbors": k, "summary": {"database": {**s, "max_f": 0.5 + k / 100}},
                 "summary_moving": {"database": s}} for k in neighbors for m in masses]

    monkeypatch.setattr(bench, "run_one", fake_run_one)
    out = tmp_path / "o.jsonl"
    old = {"half": "first", "n_segments": 64, "n_words": 81, "mass": 0.75, "seed": 0,
           "summary": {"database": {"max_f": 0.4, "vs_best_direct": 0.0,
                                    "vs_word_images": 0.0, "vs_blur": 0.0}},
           "summary_moving": {"database": {"max_f": 0.4, "vs_best_direct": 0.0,
                                           "vs_word_images": 0.0, "vs_blur": 0.0}}}
    out.write_text(json.dumps(old) + "\n")  # a record from before: n_neighbors 1
    args = ["--data", str(tmp_path), "--out", str(out), "--segments", "64", "--words", "81",
            "--masses", "0.75", "--seeds", "0", "1", "--halves", "first", "--n-jobs", "1"]
    bench.main(args + ["--neighbors", "1"])
    assert fits == [("first", 1, (1,))]  # seed 0's descent was already there
    fits.clear()
    bench.main(args + ["--neighbors", "9", "1", "9"])
    assert sorted(fits) == [("first", 0, (9, 1)), ("first", 1, (9, 1))]
    keys = [bench._key(json.loads(line)) for line in out.read_text().splitlines()]
    # the old record, seed 1's descent, then both seeds' both counts (one fit each scores
    # the descent again): four settings
    assert len(keys) == 6 and len(set(keys)) == 4
    records = {bench._key(r): r for r in map(json.loads, out.read_text().splitlines())}
    rows = bench.summarise(list(records.values())).splitlines()[2:]
    assert [r.split(" | ")[3] for r in rows] == ["1", "9"]
    with pytest.raises(SystemExit):
        bench.main(args + ["--neighbors", "0"])
