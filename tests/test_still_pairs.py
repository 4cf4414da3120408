"""``AppearanceChangePredictor(still_threshold=t)``: the training pairs where the camera
stood (``spacp.datasets.still_frames``, either condition) are left out of ``fit``, the
first pair of a stop kept (docs/experiments.md, "Station stops among the training pairs")."""

import pickle

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError
from test_aligned_painting import PREDICTOR_COMMANDS

import spacp
from spacp import AppearanceChangePredictor
from spacp.cli import _predictor_params, _short, build_parser, main
from spacp.datasets import ImageSequence, make_route, still_frames
from spacp.persistence import read_manifest

from helpers import with_params


def _small(**params):
    return AppearanceChangePredictor(random_state=0, n_vocabularies=2, **params).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16)


@pytest.fixture(scope="module")
def stops():
    """Eight moving pairs with a stop of three frames after pair 2 (pairs 3-5 copies of
    pair 2 in both conditions) and pair 8 still in winter only (summer moved on)."""
    route = make_route(n_frames=8, image_size=(40, 72), conditions=("summer", "winter"),
                       random_state=3)
    S, W = list(route["summer"]), list(route["winter"])
    S = S[:3] + [S[2].copy() for _ in range(3)] + S[3:6] + S[6:]
    W = W[:3] + [W[2].copy() for _ in range(3)] + W[3:6] + W[6:]
    # pair 9 keeps winter frame 8's image: still in winter; its summer is another frame
    W.insert(9, W[8].copy())
    S.insert(9, np.ascontiguousarray(S[8][:, ::-1]))
    return S, W


@pytest.fixture(scope="module")
def fitted(stops):
    S, W = stops
    return _small(still_threshold=2.0).fit(S, W)


def _same_model(a, b, images):
    for x, y in zip(a.predict(images), b.predict(images)):
        np.testing.assert_array_equal(x, y)
    for (va, ta, da), (vb, tb, db) in zip(a._members(), b._members()):
        np.testing.assert_array_equal(va.word_counts_, vb.word_counts_)
        np.testing.assert_array_equal(ta.word_patches_, tb.word_patches_)
        assert (da.counts_ != db.counts_).nnz == 0
    for x, y in zip([a.aligned_patches_, *a.extra_aligned_patches_],
                    [b.aligned_patches_, *b.extra_aligned_patches_]):
        np.testing.assert_array_equal(x, y)


def test_the_still_pairs_are_the_still_frames_of_either_condition(stops, fitted):
    S, W = stops
    # the mask computed independently, each condition on its own, then either
    expected = np.flatnonzero(still_frames(S) | still_frames(W))
    assert fitted.still_pairs_.tolist() == expected.tolist() == [3, 4, 5, 9]
    assert fitted.still_pairs_.dtype == np.int64


def test_fit_is_a_fit_on_the_moving_pairs_bit_for_bit(stops, fitted):
    S, W = stops
    keep = [i for i in range(len(S)) if i not in (3, 4, 5, 9)]
    plain = _small().fit([S[i] for i in keep], [W[i] for i in keep])
    assert plain.still_pairs_.tolist() == []
    _same_model(fitted, plain, S[:4])
    # and not the model of every pair: the repeats did count before
    every = _small().fit(S, W)
    assert not np.array_equal(every.vocabulary_source_.word_counts_,
                              fitted.vocabulary_source_.word_counts_)


def test_a_lazy_sequence_is_left_out_of_as_a_list(stops, fitted):
    S, W = stops
    lazy = _small(still_threshold=2.0).fit(ImageSequence.from_array(np.stack(S)),
                                           ImageSequence.from_array(np.stack(W)))
    assert lazy.still_pairs_.tolist() == fitted.still_pairs_.tolist()
    _same_model(lazy, fitted, S[:3])


def test_none_or_no_still_pair_leaves_the_model_as_it_was(stops):
    S, W = stops
    keep = [0, 1, 2, 6, 7, 8]  # moving pairs only
    X, y = [S[i] for i in keep], [W[i] for i in keep]
    plain = _small().fit(X, y)
    for threshold in (2.0, 0.0):  # 0: nothing is below it
        model = _small(still_threshold=threshold).fit(X, y)
        assert model.still_pairs_.tolist() == []
        _same_model(model, plain, X[:2])
    # a stop of identical frames is still at any threshold above 0
    assert _small(still_threshold=1e-9).fit(S, W).still_pairs_.tolist()[:3] == [3, 4, 5]


def test_a_whole_stop_trains_as_its_first_pair(stops):
    S, W = stops
    same = [S[0]] * 4, [W[0]] * 4
    model = _small(still_threshold=2.0).fit(*same)
    assert model.still_pairs_.tolist() == [1, 2, 3]
    _same_model(model, _small().fit(same[0][:1], same[1][:1]), same[0][:1])


def test_the_caller_s_images_are_not_modified(stops):
    S, W = stops
    before = [x.copy() for x in S]
    _small(still_threshold=2.0).fit(S, W)
    assert len(S) == len(before) and all(np.array_equal(a, b) for a, b in zip(S, before))


@pytest.mark.parametrize("bad", [True, -1, -0.5, 255.5, np.inf, np.nan, "2"])
def test_a_bad_threshold_is_refused_naming_it(stops, bad):
    S, W = stops
    with pytest.raises(InvalidParameterError, match="still_threshold"):
        _small(still_threshold=bad).fit(S[:3], W[:3])


def test_the_parameter_is_an_estimator_parameter(fitted):
    assert fitted.get_params()["still_threshold"] == 2.0
    assert clone(fitted).still_threshold == 2.0
    assert not hasattr(clone(fitted), "still_pairs_")
    assert AppearanceChangePredictor().still_threshold is None
    assert fitted.inverse().still_pairs_.tolist() == fitted.still_pairs_.tolist()


def test_model_files_and_pickles_keep_the_pairs_left_out(fitted, stops, tmp_path, capsys):
    from test_model_format import tampered

    S, _ = stops
    path = spacp.save(fitted, tmp_path / "m.spacp")
    loaded = spacp.load(path)
    assert loaded.still_threshold == 2.0 and loaded.still_pairs_.tolist() == [3, 4, 5, 9]
    np.testing.assert_array_equal(loaded.predict(S[0]), fitted.predict(S[0]))
    revived = pickle.loads(pickle.dumps(fitted))
    assert revived.still_pairs_.tolist() == [3, 4, 5, 9]

    def drop(manifest, arrays):  # what spacp wrote before the option
        manifest["model"]["params"].pop("still_threshold")
        manifest["model"]["state"].pop("still_pairs_")
        for name in [n for n in manifest["arrays"] if n.endswith("still_pairs_")]:
            arrays.pop(manifest["arrays"].pop(name)["member"])

    old = spacp.load(tampered(path, tmp_path / "old.spacp", drop))
    assert old.still_threshold is None and old.still_pairs_.tolist() == []
    np.testing.assert_array_equal(old.predict(S[0]), fitted.predict(S[0]))
    state = {k: v for k, v in fitted.__dict__.items()
             if k not in ("still_threshold", "still_pairs_")}
    unpickled = AppearanceChangePredictor.__new__(AppearanceChangePredictor)
    unpickled.__setstate__(state)
    assert unpickled.still_pairs_.tolist() == []

    def bad(manifest, arrays):  # a negative pair index, the manifest told of its dtype
        name = next(n for n in manifest["arrays"] if n.endswith("still_pairs_"))
        member = manifest["arrays"][name]["member"]
        arrays[member] = -np.ones(len(arrays[member]), np.int8)
        manifest["arrays"][name]["dtype"] = arrays[member].dtype.str

    # the bounds check, not the member's header disagreeing with the manifest
    with pytest.raises(ValueError, match=r"still_pairs_ holds values in \[-1, -1\]; they "
                                         r"must lie in \[0, inf\)"):
        spacp.load(tampered(path, tmp_path / "bad.spacp", bad))


@pytest.mark.parametrize("values", [[5, 3, 4, 9], [3, 3, 5, 9], [0, 3, 4, 5]],
                         ids=["unsorted", "repeated", "the first pair"])
def test_a_file_whose_still_pairs_fit_cannot_have_written_is_refused(fitted, tmp_path, values):
    from test_model_format import tampered

    path = spacp.save(fitted, tmp_path / "m.spacp")

    def swap(manifest, arrays):  # the same count, in an order fit never writes
        name = next(n for n in manifest["arrays"] if n.endswith("still_pairs_"))
        arrays[manifest["arrays"][name]["member"]] = np.array(values, np.int64)
        manifest["arrays"][name]["dtype"] = np.dtype(np.int64).str

    with pytest.raises(ValueError, match=r"still_pairs_ must be increasing training-pair "
                                         r"indices from 1 on, each once; got \["
                                         + ", ".join(map(str, values))):
        spacp.load(tampered(path, tmp_path / "swapped.spacp", swap))


@pytest.mark.parametrize("values", [[5, 3, 4, 9], [3, 3], [0, 3], [-1]],
                         ids=["unsorted", "repeated", "the first pair", "negative"])
def test_save_refuses_the_still_pairs_load_would_refuse(fitted, tmp_path, values):
    # set by hand: save writes nothing rather than a file load refuses
    acp = with_params(fitted)
    acp.still_pairs_ = np.array(values, np.int64)
    path = tmp_path / "m.spacp"
    with pytest.raises(ValueError, match=r"still_pairs_ must be increasing training-pair "
                                         r"indices from 1 on, each once; got \["
                                         + ", ".join(map(str, values))
                                         + r"\] Nothing was written\."):
        spacp.save(acp, path)
    assert not path.exists()
    acp.still_pairs_ = np.array([1, 4], np.int64)  # what fit can write is written
    assert spacp.load(spacp.save(acp, path)).still_pairs_.tolist() == [1, 4]


def test_the_command_line_takes_the_threshold(tmp_path, capsys):
    parser = build_parser()
    for command in PREDICTOR_COMMANDS:
        args = parser.parse_args(command + ["--still-threshold", "2"])
        assert _predictor_params(args) == {"still_threshold": 2.0}, command
        assert "still_threshold" not in _predictor_params(parser.parse_args(command))
        for bad in ("-1", "256", "nan", "inf", "two"):
            with pytest.raises(SystemExit):
                parser.parse_args(command + ["--still-threshold", bad])
        args = parser.parse_args(command + ["--n-words", "auto"])
        assert _predictor_params(args) == {"vocabulary__n_words": "auto"}, command
        for bad in ("Auto", "0", "many"):
            with pytest.raises(SystemExit):
                parser.parse_args(command + ["--n-words", bad])
    err = capsys.readouterr().err
    assert "grey levels in [0, 255]" in err
    assert "expected a positive number of words or auto, got 'many'" in err


def write_pairs(stops, root):
    """The stops' pairs as two folders of PNGs, ``root/a`` and ``root/b`` (000.png, ...)."""
    import cv2

    for name, frames in zip(("a", "b"), stops):
        (root / name).mkdir()
        for i, frame in enumerate(frames):
            cv2.imwrite(str(root / name / f"{i:03d}.png"), frame[:, :, ::-1])


def test_spacp_fit_reports_and_saves_the_pairs_left_out(stops, tmp_path, capsys):
    write_pairs(stops, tmp_path)
    out = tmp_path / "m.spacp"
    assert main(["fit", "--source", str(tmp_path / "a"), "--target", str(tmp_path / "b"),
                 "-o", str(out), "--still-threshold", "2", "--n-superpixels", "40",
                 "--n-words", "16", "--vocabularies", "1", "--quiet"]) == 0
    assert "12 training pairs (4 still ones left out)" in capsys.readouterr().out
    assert spacp.load(out).still_pairs_.tolist() == [3, 4, 5, 9]
    named = ["003.png", "004.png", "005.png", "009.png"]
    assert read_manifest(out)["training"]["still_pairs"] == named
    # an unreadable pair skipped: the indices are of the pairs read, the names the files'
    (tmp_path / "a" / "001.png").write_bytes(b"not a png")
    with pytest.warns(UserWarning, match=r"skipped .*001\.png"):
        assert main(["fit", "--source", str(tmp_path / "a"), "--target", str(tmp_path / "b"),
                     "-o", str(out), "--still-threshold", "2", "--n-superpixels", "40",
                     "--n-words", "16", "--vocabularies", "1", "--quiet", "--on-error",
                     "skip"]) == 0
    assert "11 training pairs (4 still ones left out)" in capsys.readouterr().out
    assert spacp.load(out).still_pairs_.tolist() == [2, 3, 4, 8]
    assert read_manifest(out)["training"]["still_pairs"] == named
    assert main(["info", str(out)]) == 0
    assert ("still_pairs=['003.png', '004.png', '005.png', '009.png']"
            in capsys.readouterr().out)
    # a stop of hundreds of pairs: info prints the count and the ends
    assert _short([f"{i:03d}.png" for i in range(200)]) == (
        "[200 items: '000.png', '001.png', '002.png', ..., '199.png']")


def test_a_predictor_with_the_threshold_set_after_fit_keeps_its_model(fitted, stops):
    S, _ = stops
    # still_threshold is read by fit alone: changing it after fit changes no prediction
    np.testing.assert_array_equal(with_params(fitted, still_threshold=None).predict(S[0]),
                                  fitted.predict(S[0]))


def test_auto_words_follow_the_pairs_kept(stops):
    from test_vocabulary import _words_by_counting

    S, W = stops
    auto = dict(vocabulary__n_words="auto", vocabulary__depth=2,
                vocabulary__descriptors_per_word=12)
    every = _small().set_params(**auto).fit(S, W)
    moving = _small(still_threshold=2.0).set_params(**auto).fit(S, W)
    for model in (every, moving):
        for k, (src, dst, _) in enumerate(model._members()):
            for voc in (src, dst):  # each from the descriptors it was given
                n = int(voc.word_counts_.sum())
                assert voc.n_words_ == _words_by_counting(n, 12, 2), (k, n)
    # 12 pairs of ~40 superpixels: 6 ** 2 words; the 8 kept: 5 ** 2
    assert every.vocabulary_source_.n_words_ == 36
    assert moving.vocabulary_source_.n_words_ == 25
    # the model of fitting the kept pairs with their word count told
    kept = [i for i in range(len(S)) if i not in moving.still_pairs_]
    told = _small().set_params(vocabulary__n_words=25, vocabulary__depth=2).fit(
        [S[i] for i in kept], [W[i] for i in kept])
    assert [v.n_words_ for m in moving._members() for v in m[:2]] == [25] * 4
    _same_model(moving, told, S[:2])
