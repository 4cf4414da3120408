"""A hostile user's review of ``AppearanceChangePredictor(n_vocabularies=K)`` (commit
52047b9): each test says what went wrong before its fix."""

import sys
from pathlib import Path

import numpy as np
import pytest

import spacp
from spacp import AppearanceChangePredictor

sys.path.insert(0, str(Path(__file__).parent))

N_SEGMENTS, N_WORDS, DEPTH = 50, 9, 2


def _acp(**kw):
    return AppearanceChangePredictor(random_state=4, **kw).set_params(
        segmenter__n_segments=N_SEGMENTS, vocabulary__n_words=N_WORDS, vocabulary__depth=DEPTH)


@pytest.fixture(scope="module")
def pairs(small_route):
    return list(small_route["summer"][:8]), list(small_route["winter"][:8])


@pytest.fixture(scope="module")
def query(small_route):
    return small_route["summer"][12]


@pytest.mark.parametrize("fitted, changed", [(1, 3), (3, 1), (3, 0), (3, "2")])
def test_n_vocabularies_changed_after_fit_is_refused_by_predict_and_save(
        pairs, query, tmp_path, fitted, changed):
    """Before: ``set_params(n_vocabularies=...)`` after ``fit`` was silently ignored by
    ``predict``/``word_images``/``inverse`` (a 3-member model set to 1 still averaged 3
    members; set to 0 or "2" it predicted as before), and ``spacp.save`` wrote a file that
    ``spacp.load`` then refused ("extra_vocabularies_source_ holds 0 members")."""
    acp = _acp(n_vocabularies=fitted).fit(*pairs)
    acp.set_params(n_vocabularies=changed)
    for call in (lambda: acp.predict(query), lambda: acp.word_images(query),
                 lambda: acp.inverse()):
        with pytest.raises(ValueError, match="n_vocabularies"):
            call()
    path = tmp_path / "changed.spacp"
    with pytest.raises(ValueError, match="n_vocabularies"):
        spacp.save(acp, path)
    assert not path.exists()
    acp.set_params(n_vocabularies=fitted)  # set back: it predicts and saves again
    spacp.save(acp, path)
    np.testing.assert_array_equal(spacp.load(path).predict(query), acp.predict(query))


def test_members_lists_of_different_lengths_are_refused(pairs, query):
    """Before: the members were ``zip``-ped, so extra lists of different lengths (set by
    hand) were silently cut to the shortest, and predict averaged fewer members than
    ``n_vocabularies`` says."""
    acp = _acp(n_vocabularies=3).fit(*pairs)
    acp.extra_dictionaries_ = acp.extra_dictionaries_[:1]
    with pytest.raises(ValueError, match="extra_dictionaries_ holds 1 members; "
                       "n_vocabularies=3 needs 2"):
        acp.predict(query)


@pytest.mark.parametrize("own", [5, "RandomState"])
def test_the_first_member_is_the_single_model_with_a_seeded_vocabulary(pairs, query, own):
    """Before: with ``random_state=None`` and ``vocabulary__random_state`` set, every
    member (the first one too) was drawn from the vocabulary's seed, so the first member
    of ``n_vocabularies=3`` was not the model ``n_vocabularies=1`` fits (as it is with
    ``random_state`` set), and the vocabulary's own seed was never used."""
    def model(k):
        seed = np.random.RandomState(5) if own == "RandomState" else own
        return AppearanceChangePredictor(n_vocabularies=k).set_params(
            segmenter__n_segments=N_SEGMENTS, vocabulary__n_words=N_WORDS,
            vocabulary__depth=DEPTH, vocabulary__random_state=seed).fit(*pairs)

    one, three = model(1), model(3)
    for a, b in ((one.vocabulary_source_, three.vocabulary_source_),
                 (one.vocabulary_target_, three.vocabulary_target_)):
        np.testing.assert_array_equal(a.node_centers_, b.node_centers_)
    assert (one.dictionary_.counts_ != three.dictionary_.counts_).nnz == 0
    assert not np.array_equal(three.vocabulary_source_.node_centers_,
                              three.extra_vocabularies_source_[0].node_centers_)
    assert not np.array_equal(three.extra_vocabularies_source_[0].node_centers_,
                              three.extra_vocabularies_source_[1].node_centers_)
    np.testing.assert_array_equal(one.predict(query), model(1).predict(query))


def test_an_unfitted_extra_dictionary_in_a_file_is_named(pairs, tmp_path):
    """Before: a file whose extra_dictionaries_[0] has no fitted state was refused with
    "'TranslationDictionary' object has no attribute 'n_source_words_'", naming neither
    the member nor what is wrong."""
    from test_model_format import tampered

    path = spacp.save(_acp(n_vocabularies=2).fit(*pairs), tmp_path / "two.spacp")

    def unfit(m, a):
        m["model"]["state"]["extra_dictionaries_"]["estimators"][0]["state"] = {}

    with pytest.raises(spacp.ModelFileError, match=r"extra_dictionaries_\[0\] is not fitted"):
        spacp.load(tampered(path, tmp_path / "t.spacp", unfit))


def test_spacp_fit_refuses_too_many_vocabularies_before_it_starts(tmp_path, small_route,
                                                                   capsys):
    """Before: ``spacp fit --vocabularies 65`` passed argparse, read the images, created
    the cache folder OUT.cache (left behind, empty) and then failed naming the library's
    ``n_vocabularies`` parameter instead of the option."""
    import cv2

    from spacp.cli import main

    for c in ("summer", "winter"):
        (tmp_path / c).mkdir()
        for i, im in enumerate(small_route[c][:4]):
            cv2.imwrite(str(tmp_path / c / f"{i:03d}.png"), im[:, :, ::-1])
    out = tmp_path / "m.spacp"
    with pytest.raises(SystemExit) as info:
        main(["fit", "--source", str(tmp_path / "summer"), "--target",
              str(tmp_path / "winter"), "-o", str(out), "--vocabularies", "65", "--quiet"])
    assert info.value.code == 2
    assert "argument --vocabularies: expected an integer from 1 to 64, got 65" in \
        capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "m.spacp.cache").exists()
