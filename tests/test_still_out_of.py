"""``AppearanceChangePredictor(still_threshold=t, still_out_of="vocabularies")``: the still
training pairs are left out of the vocabularies' k-means only; every pair is still described,
given its words and counted into the word patches, the aligned patches and the dictionary
(docs/sp_acp.md, "Still training pairs")."""

import numpy as np
import pytest
from scipy import sparse
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError
from test_still_pairs import _small, stops  # noqa: F401  (stops: the fixture)

import spacp
from spacp import AppearanceChangePredictor, HierarchicalVocabulary, TranslationDictionary

from helpers import load_benchmark


def _counted(**params):
    return _small(still_threshold=2.0, still_out_of="vocabularies", **params)


@pytest.fixture(scope="module")
def counted(stops):  # noqa: F811
    S, W = stops
    return _counted().fit(S, W)


def _reference_counts(model, member, S, W):
    """Slow reference: every pair segmented and described by the model's stages, its
    superpixels given words by the member's trees, the words' superpixels counted and the
    pixel co-occurrences of the two conditions' words summed, pair by pair."""
    src, dst, _ = model._members()[member]
    words = [np.zeros(src.n_words_, np.int64), np.zeros(dst.n_words_, np.int64)]
    counts = np.zeros((src.n_words_, dst.n_words_), np.int64)
    for a, b in zip(S, W):
        maps = []
        for k, (image, voc) in enumerate(((a, src), (b, dst))):
            seg = model.segmenter_.transform(image)
            w = voc.predict(model.descriptor_.transform(seg))
            words[k] += np.bincount(w, minlength=voc.n_words_)
            maps.append(w[seg.labels])
        np.add.at(counts, (maps[0].ravel(), maps[1].ravel()), 1)
    return words, counts


def test_the_trees_are_the_moving_pairs_and_the_counts_every_pair(stops, counted):  # noqa: F811
    S, W = stops
    assert counted.still_pairs_.tolist() == [3, 4, 5, 9]
    out_of_fit = _small(still_threshold=2.0).fit(S, W)
    for k, ((va, ta, da), (vb, tb, db)) in enumerate(zip(counted._members(),
                                                         out_of_fit._members())):
        # the partition: the moving pairs' alone, bit for bit
        np.testing.assert_array_equal(va.cluster_centers_, vb.cluster_centers_)
        np.testing.assert_array_equal(ta.cluster_centers_, tb.cluster_centers_)
        # what is painted: every pair, the still ones included
        words, counts = _reference_counts(counted, k, S, W)
        np.testing.assert_array_equal(va.word_counts_, words[0])
        np.testing.assert_array_equal(ta.word_counts_, words[1])
        assert (sparse.csr_matrix(counts) != da.counts_).nnz == 0
        assert int(da.counts_.sum()) == sum(im.shape[0] * im.shape[1] for im in S)
        assert int(db.counts_.sum()) < int(da.counts_.sum())  # the fit's: moving pairs only


def test_it_differs_from_both_neighbours(stops, counted):  # noqa: F811
    S, W = stops
    every = _small().fit(S, W)
    out_of_fit = _small(still_threshold=2.0).fit(S, W)
    assert not np.array_equal(counted.vocabulary_source_.cluster_centers_,
                              every.vocabulary_source_.cluster_centers_)
    assert not np.array_equal(counted.vocabulary_target_.word_patches_,
                              out_of_fit.vocabulary_target_.word_patches_)
    assert not np.array_equal(counted.aligned_patches_, out_of_fit.aligned_patches_)


def test_auto_words_count_the_descriptors_the_trees_learn_from(stops):  # noqa: F811
    S, W = stops
    auto = dict(vocabulary__n_words="auto", vocabulary__depth=2,
                vocabulary__descriptors_per_word=12)
    counted = _counted().set_params(**auto).fit(S, W)
    out_of_fit = _small(still_threshold=2.0).set_params(**auto).fit(S, W)
    assert [v.n_words_ for m in counted._members() for v in m[:2]] == \
        [v.n_words_ for m in out_of_fit._members() for v in m[:2]] == [25] * 4


def test_no_threshold_or_no_still_pair_leaves_the_model_as_it_was(stops):  # noqa: F811
    S, W = stops
    moving = [i for i in range(len(S)) if i not in (3, 4, 5, 9)]
    S, W = [S[i] for i in moving], [W[i] for i in moving]
    a = _small().fit(S, W)
    for b in (_small(still_out_of="vocabularies").fit(S, W), _counted().fit(S, W)):
        assert b.still_pairs_.tolist() == []
        for x, y in zip(a.predict(S[:2]), b.predict(S[:2])):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("bad", ["counts", "", None, True, 1])
def test_a_bad_value_is_refused_naming_it(stops, bad):  # noqa: F811
    S, W = stops
    with pytest.raises(InvalidParameterError, match="still_out_of"):
        _small(still_threshold=2.0, still_out_of=bad).fit(S[:3], W[:3])


def test_an_estimator_parameter_kept_by_model_files(counted, stops, tmp_path):  # noqa: F811
    S, _ = stops
    assert clone(counted).get_params()["still_out_of"] == "vocabularies"
    assert AppearanceChangePredictor().still_out_of == "fit"
    spacp.save(counted, tmp_path / "m.spacp")
    back = spacp.load(tmp_path / "m.spacp")
    assert back.still_out_of == "vocabularies" and back.still_pairs_.tolist() == [3, 4, 5, 9]
    for x, y in zip(back.predict(S[:2]), counted.predict(S[:2])):
        np.testing.assert_array_equal(x, y)


class _OwnVocabulary(HierarchicalVocabulary):
    """A vocabulary of another kind (its own fit): the predictor fits it in memory."""

    def _fit(self, X):
        return super()._fit(X)


def test_a_vocabulary_of_another_kind_is_fitted_on_the_moving_pairs(stops):  # noqa: F811
    S, W = stops
    vocabulary = _OwnVocabulary(n_words=16)
    own = _counted().set_params(vocabulary=vocabulary, n_vocabularies=1).fit(S, W)
    ours = _counted().set_params(n_vocabularies=1).fit(S, W)
    np.testing.assert_array_equal(own.vocabulary_source_.cluster_centers_,
                                  ours.vocabulary_source_.cluster_centers_)
    # counted over every pair, as the streamed fit counts them
    assert (own.dictionary_.counts_ != ours.dictionary_.counts_).nnz == 0


class _OwnDictionary(TranslationDictionary):
    """A dictionary of another kind (its own fit): the predictor fits in memory."""

    def fit(self, *args, **kwargs):
        return super().fit(*args, **kwargs)


@pytest.mark.parametrize("stage", ["vocabulary", "dictionary"])
def test_fitted_in_memory_the_words_and_patches_are_every_pair_s(stops, counted, stage):  # noqa: F811
    # a spacp vocabulary fitted in memory (a subclass of its own, or beside a dictionary
    # of another kind) is fitted on the moving pairs, then its word counts and word
    # patches are those of every pair, as the streamed fit makes them: the same model
    S, W = stops
    own = {"vocabulary": _OwnVocabulary(n_words=16), "dictionary": _OwnDictionary()}[stage]
    memory = _counted().set_params(**{stage: own}).set_params(vocabulary__n_words=16).fit(S, W)
    for (va, ta, da), (vb, tb, db) in zip(memory._members(), counted._members()):
        np.testing.assert_array_equal(va.cluster_centers_, vb.cluster_centers_)
        for a, b in ((va, vb), (ta, tb)):
            np.testing.assert_array_equal(a.word_counts_, b.word_counts_)
            np.testing.assert_array_equal(a.word_patches_, b.word_patches_)
        assert (da.counts_ != db.counts_).nnz == 0
    for x, y in zip([memory.aligned_patches_, *memory.extra_aligned_patches_],
                    [counted.aligned_patches_, *counted.extra_aligned_patches_]):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(memory.predict(S[:3]), counted.predict(S[:3])):
        np.testing.assert_array_equal(x, y)


def test_a_file_written_before_the_option_loads_out_of_the_fit(counted, tmp_path):
    from test_model_format import tampered

    path = spacp.save(counted, tmp_path / "m.spacp")

    def drop(manifest, arrays):  # what spacp wrote before the option
        manifest["model"]["params"].pop("still_out_of")

    old = spacp.load(tampered(path, tmp_path / "old.spacp", drop))
    assert old.still_out_of == "fit"
    state = {k: v for k, v in counted.__dict__.items() if k != "still_out_of"}
    unpickled = AppearanceChangePredictor.__new__(AppearanceChangePredictor)
    unpickled.__setstate__(state)
    assert unpickled.get_params()["still_out_of"] == "fit"


def test_the_command_line_takes_it():
    from test_aligned_painting import PREDICTOR_COMMANDS

    from spacp.cli import _predictor_params, build_parser

    parser = build_parser()
    for command in PREDICTOR_COMMANDS:
        args = parser.parse_args(command + ["--still-threshold", "2", "--still-out-of",
                                            "vocabularies"])
        assert _predictor_params(args) == {"still_threshold": 2.0,
                                           "still_out_of": "vocabularies"}, command
        assert "still_out_of" not in _predictor_params(parser.parse_args(command))
        with pytest.raises(SystemExit):
            parser.parse_args(command + ["--still-out-of", "counts"])


def test_the_command_line_refuses_it_without_a_threshold(tmp_path, capsys):
    # without --still-threshold no pair is still: the option would change nothing, so it
    # is refused (as benchmarks/bench_seed_lottery.py refuses it) before anything is read
    from spacp.cli import main

    missing = tmp_path / "missing"
    for command in (["fit", "--source", str(missing), "--target", str(missing), "-o",
                     str(tmp_path / "m.spacp")],
                    ["demo", "--data", str(missing), "--out", str(tmp_path / "demo")],
                    ["experiment", "season-pairs", "--data", str(missing), "--out",
                     str(tmp_path / "exp")]):
        for value in ("vocabularies", "fit"):
            assert main(command + ["--still-out-of", value]) == 2, command
            err = capsys.readouterr().err
            assert "--still-out-of needs --still-threshold" in err, (command, err)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_spacp_fit_says_what_the_still_pairs_are_left_out_of(stops, tmp_path, capsys):  # noqa: F811
    from test_still_pairs import write_pairs

    from spacp.cli import main
    from spacp.persistence import read_manifest

    write_pairs(stops, tmp_path)
    out = tmp_path / "m.spacp"
    assert main(["fit", "--source", str(tmp_path / "a"), "--target", str(tmp_path / "b"),
                 "-o", str(out), "--still-threshold", "2", "--still-out-of", "vocabularies",
                 "--n-superpixels", "40", "--n-words", "16", "--vocabularies", "1",
                 "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "12 training pairs (4 still ones left out of the vocabularies' k-means)" in said
    model = spacp.load(out)
    assert model.still_out_of == "vocabularies" and model.still_pairs_.tolist() == [3, 4, 5, 9]
    assert read_manifest(out)["training"]["still_pairs"] == ["003.png", "004.png", "005.png",
                                                             "009.png"]


def test_the_benchmark_keeps_the_records_of_either_apart():
    import argparse
    import json

    bench = load_benchmark("bench_seed_lottery")

    def key(**options):
        a = argparse.Namespace(segments=None, words=None, mass=None, vocabularies=1,
                               pairs=None, still_threshold=None, still_out_of="fit")
        a.__dict__.update(options)
        record = {"fold": 0, "seed": 0, "setting": bench._setting(a)}
        return bench._key(json.loads(json.dumps(record)))  # as read back on resume

    every, out_of_fit = key(), key(still_threshold=2.0)
    counted = key(still_threshold=2.0, still_out_of="vocabularies")
    assert len({every, out_of_fit, counted}) == 3
    assert out_of_fit[-1] == 2.0  # the records written before the option keep their keys
    # a setting naming the default ("fit") is the setting without it, as a painting of
    # "translation" or a share of 0 is
    named = {"fold": 0, "seed": 0, "setting": {"vocabularies": 1, "still_threshold": 2.0,
                                               "still_out_of": "fit"}}
    assert bench._key(named) == out_of_fit
    with pytest.raises(SystemExit):
        bench.main(["--data", ".", "--still-out-of", "vocabularies"])
