"""AppearanceChangePredictor(n_vocabularies=K): K members (a source and a target vocabulary
and their dictionary, each pair its own seed) fitted from one description of the pairs, the
prediction the mean of the members' paintings (issue 23: the seed lottery of coarse
vocabularies). Checked against members built by hand from the public stages."""

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils import check_random_state

import spacp
import spacp._image_features as features_module
import spacp.predictor as predictor_module
from spacp import (
    AppearanceChangePredictor,
    HierarchicalVocabulary,
    SuperpixelDescriptor,
    SuperpixelSegmenter,
    TranslationDictionary,
)
from spacp.cli import main
from spacp.synthesis import paint
from spacp.types import SuperpixelFeatures

N_SEGMENTS, N_WORDS, DEPTH = 70, 27, 3


def _acp(**kw):
    return AppearanceChangePredictor(random_state=4, **kw).set_params(
        segmenter__n_segments=N_SEGMENTS, vocabulary__n_words=N_WORDS, vocabulary__depth=DEPTH,
        dictionary__mass=0.75)


@pytest.fixture(scope="module")
def pairs(small_route):
    return list(small_route["summer"][:12]), list(small_route["winter"][:12])


@pytest.fixture(scope="module")
def queries(small_route):
    return list(small_route["summer"][12:15])


@pytest.fixture(scope="module")
def three(pairs):
    return _acp(n_vocabularies=3).fit(*pairs)


def _features(images):
    seg = SuperpixelSegmenter(n_segments=N_SEGMENTS)
    desc = SuperpixelDescriptor()
    out = []
    for im in images:
        s = seg.transform(im)
        out.append(SuperpixelFeatures(s, desc.transform(s)))
    return out


def _by_hand(pairs, seeds, mass=0.75):
    """The members from the public stages, one vocabulary pair a member, seeded in turn."""
    f_src, f_dst = _features(pairs[0]), _features(pairs[1])
    members = []
    for k in range(len(seeds) // 2):
        va = HierarchicalVocabulary(n_words=N_WORDS, depth=DEPTH, random_state=int(seeds[2 * k]))
        vb = HierarchicalVocabulary(n_words=N_WORDS, depth=DEPTH,
                                    random_state=int(seeds[2 * k + 1]))
        maps_a, maps_b = va.fit_transform(f_src), vb.fit_transform(f_dst)
        d = TranslationDictionary(mass=mass).fit(maps_a, maps_b, va.cluster_centers_,
                                                 vb.cluster_centers_)
        members.append((va, vb, d))
    return members


def test_the_prediction_is_the_mean_of_the_members_paintings(pairs, queries, three):
    seeds = check_random_state(4).randint(0, 2**31 - 1, size=6)
    members = _by_hand(pairs, seeds)
    for got, ref in zip(three._members(), members):  # the same members
        for a, b in zip(got[:2], ref[:2]):
            np.testing.assert_array_equal(a.node_centers_, b.node_centers_)
            np.testing.assert_array_equal(a.word_patches_, b.word_patches_)
        assert (got[2].counts_ != ref[2].counts_).nnz == 0
    floats = [q.astype(np.float32) / 255 for q in queries]
    predicted = three.predict(floats)
    for f, pred in zip(_features(queries), predicted):
        paintings = []
        for va, vb, d in members:
            T = d.translation_matrix(0.75).toarray()
            table = np.einsum("ab,bijc->aijc", T, vb.word_patches_.astype(np.float64))
            paintings.append(paint(f.segmentation, table.astype(np.float32), va.predict(f)))
        np.testing.assert_allclose(pred, np.clip(np.mean(paintings, axis=0), 0, 1), atol=2e-6)
    # and the word images: the mean of every member's own-word painting
    words = three.word_images(floats[0])
    f = _features(queries[:1])[0]
    ref = np.mean([paint(f.segmentation, va.word_patches_, va.predict(f))
                   for va, _, _ in members], axis=0)
    np.testing.assert_allclose(words, np.clip(ref, 0, 1), atol=2e-6)


def test_the_first_member_is_the_single_model_and_the_others_differ(pairs, queries, three):
    one = _acp().fit(*pairs)
    assert one.extra_vocabularies_source_ == [] and one.extra_dictionaries_ == []
    np.testing.assert_array_equal(one.vocabulary_source_.node_centers_,
                                  three.vocabulary_source_.node_centers_)
    assert (one.dictionary_.counts_ != three.dictionary_.counts_).nnz == 0
    assert len(three.extra_vocabularies_source_) == len(three.extra_dictionaries_) == 2
    centres = [m[0].node_centers_ for m in three._members()]
    assert not np.array_equal(centres[0], centres[1])
    assert not np.array_equal(centres[1], centres[2])
    assert not np.array_equal(one.predict(queries[0]), three.predict(queries[0]))


def test_members_are_described_once(pairs, monkeypatch):
    calls = []
    real = features_module.segment_prepared
    monkeypatch.setattr(features_module, "segment_prepared",
                        lambda *a: calls.append(1) or real(*a))
    _acp(n_vocabularies=3).fit(*pairs)
    assert len(calls) == 24  # 12 pairs, two images each: as one member
    three = _acp(n_vocabularies=3).fit(*pairs)
    calls.clear()
    three.predict(pairs[0][:2])
    assert len(calls) == 2  # and a prediction describes each image once


def test_the_streamed_fit_is_the_in_memory_fit_for_every_member(pairs, three, monkeypatch):
    monkeypatch.setattr(predictor_module, "_streams", lambda *a: False)
    ref = _acp(n_vocabularies=3).fit(*pairs)
    for a, b in zip(three._members(), ref._members()):
        for va, vb in zip(a[:2], b[:2]):
            np.testing.assert_array_equal(va.node_centers_, vb.node_centers_)
            np.testing.assert_array_equal(va.word_patches_, vb.word_patches_)
        assert (a[2].counts_ != b[2].counts_).nnz == 0


def test_without_random_state_members_of_a_seeded_vocabulary_are_drawn_apart(pairs):
    rs = np.random.RandomState(7)
    state = rs.get_state()[1].copy()
    acp = AppearanceChangePredictor(n_vocabularies=2).set_params(
        segmenter__n_segments=N_SEGMENTS, vocabulary__n_words=N_WORDS, vocabulary__depth=DEPTH,
        vocabulary__random_state=rs)
    a = clone(acp).fit(*pairs)
    b = clone(acp).fit(*pairs)
    np.testing.assert_array_equal(rs.get_state()[1], state)  # the caller's generator untouched
    assert acp.vocabulary.random_state is rs
    assert not np.array_equal(a.vocabulary_source_.node_centers_,
                              a.extra_vocabularies_source_[0].node_centers_)
    for ma, mb in zip(a._members(), b._members()):  # and deterministic
        np.testing.assert_array_equal(ma[0].node_centers_, mb[0].node_centers_)


@pytest.mark.parametrize("bad", [0, 2.5, "3", None, 65, True, np.True_])
def test_a_bad_n_vocabularies_is_named(pairs, bad):
    with pytest.raises(ValueError, match="n_vocabularies"):
        _acp(n_vocabularies=bad).fit(*pairs)


def test_inverse_swaps_every_member(pairs, queries, three):
    inv = three.inverse()
    assert inv.extra_vocabularies_source_[1] is three.extra_vocabularies_target_[1]
    assert inv.extra_dictionaries_[0].counts_.shape == three.extra_dictionaries_[0].counts_.T.shape
    np.testing.assert_array_equal(inv.inverse().predict(queries[0]), three.predict(queries[0]))
    assert inv.predict(pairs[1][0]).shape == queries[0].shape


def test_model_files_and_pickles_hold_every_member(tmp_path, queries, three, capsys):
    path = tmp_path / "three.spacp"
    spacp.save(three, path)
    loaded = spacp.load(path)
    assert loaded.n_vocabularies == 3 and len(loaded.extra_dictionaries_) == 2
    np.testing.assert_array_equal(loaded.predict(queries), three.predict(queries))
    joblib.dump(three, tmp_path / "three.joblib")
    np.testing.assert_array_equal(joblib.load(tmp_path / "three.joblib").predict(queries[0]),
                                  three.predict(queries[0]))
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "n_vocabularies=3" in out
    assert "extra_vocabularies_target_[1]: HierarchicalVocabulary" in out
    assert "extra_dictionaries_[0]: TranslationDictionary" in out


def test_a_file_whose_members_disagree_with_n_vocabularies_is_refused(tmp_path, three):
    from test_model_format import tampered

    path = tmp_path / "three.spacp"
    spacp.save(three, path)

    def drop(m, a):
        m["model"]["state"]["extra_dictionaries_"]["estimators"].pop()

    with pytest.raises(spacp.ModelFileError, match="extra_dictionaries_ holds 1 members; "
                       "n_vocabularies=3 needs 2"):
        spacp.load(tampered(path, tmp_path / "t1.spacp", drop))

    def not_a_list(m, a):
        m["model"]["state"]["extra_dictionaries_"] = {"estimators": {"class": "x"}}

    with pytest.raises(spacp.ModelFileError, match="expected a list of estimators"):
        spacp.load(tampered(path, tmp_path / "t2.spacp", not_a_list))

    def wrong_class(m, a):
        state = m["model"]["state"]
        state["extra_dictionaries_"]["estimators"][0] = \
            state["extra_vocabularies_source_"]["estimators"][0]

    with pytest.raises(spacp.ModelFileError, match="expected TranslationDictionary"):
        spacp.load(tampered(path, tmp_path / "t3.spacp", wrong_class))


def test_a_file_from_before_the_members_loads_with_one(tmp_path):
    from pathlib import Path

    old = spacp.load(Path(__file__).parent / "data" / "model-format-1.spacp")
    assert old.n_vocabularies == 1
    assert old.extra_vocabularies_source_ == old.extra_vocabularies_target_ == []
    assert old.extra_dictionaries_ == []
    state = dict(old.__dict__)  # a pickle of the predictor before the members existed
    for name in ("n_vocabularies", "extra_vocabularies_source_", "extra_vocabularies_target_",
                 "extra_dictionaries_"):
        state.pop(name)
    revived = AppearanceChangePredictor.__new__(AppearanceChangePredictor)
    revived.__setstate__(state)
    assert revived.n_vocabularies == 1 and revived.extra_dictionaries_ == []
    image = np.zeros((32, 64, 3), np.uint8)
    np.testing.assert_array_equal(revived.predict(image), old.predict(image))


def test_spacp_fit_takes_vocabularies(tmp_path, small_route):
    import cv2

    for c in ("summer", "winter"):
        (tmp_path / c).mkdir()
        for i, im in enumerate(small_route[c][:6]):
            cv2.imwrite(str(tmp_path / c / f"{i:03d}.png"), im[:, :, ::-1])
    out = tmp_path / "m.spacp"
    assert main(["fit", "--source", str(tmp_path / "summer"), "--target",
                 str(tmp_path / "winter"), "-o", str(out), "--n-superpixels", "40",
                 "--n-words", "9", "--vocabularies", "2", "--quiet"]) == 0
    model = spacp.load(out)
    assert model.n_vocabularies == 2 and len(model.extra_vocabularies_source_) == 1
    with pytest.raises(SystemExit):
        main(["fit", "--source", str(tmp_path / "summer"), "--target", str(tmp_path / "winter"),
              "-o", str(out), "--vocabularies", "0"])


def test_reports_say_how_many_members_were_averaged(tmp_path):
    import json

    from spacp.datasets import load_aligned
    from spacp.experiments import ExperimentRun, default_predictor

    root = tmp_path / "route"
    assert main(["route", "--out", str(root), "--n-frames", "10", "--size", "85x48",
                 "--conditions", "spring", "winter", "--quiet"]) == 0
    data = load_aligned({"spring": root / "spring", "winter": root / "winter"})
    acp = default_predictor(data.image_shape, 5).set_params(n_vocabularies=2)
    assert ExperimentRun(data, "spring", "winter", 5, 0, acp).info()["predictor"][
        "n_vocabularies"] == 2
    model = spacp.save(AppearanceChangePredictor(random_state=0, n_vocabularies=2).set_params(
        segmenter__n_segments=40, vocabulary__n_words=8).fit(
        list(data["spring"]), list(data["winter"])), tmp_path / "m.spacp")
    out = tmp_path / "result.json"
    assert main(["evaluate", "--database", str(root / "winter"), "--queries",
                 str(root / "spring"), "--model", str(model), "--matcher", "brief-gist",
                 "--predictions", str(tmp_path / "pred"), "--out", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["n_vocabularies"] == 2
