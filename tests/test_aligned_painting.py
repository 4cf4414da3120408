"""``AppearanceChangePredictor(painting="aligned")``: every source word painted with its
aligned patch, the mean appearance of the target training frames over the word's own
training superpixels (docs/sp_acp.md, "Aligned painting")."""

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from joblib import Memory
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import AppearanceChangePredictor
from spacp import predictor as predictor_module
from spacp._image_features import _features
from spacp._pixels import from_float, to_float_rgb
from spacp.cli import build_parser, main
from spacp.datasets import make_route
from spacp.synthesis import paint
from spacp.vocabulary import _PatchSums

from helpers import with_params

COMMITTED = Path(__file__).parent / "data" / "model-format-1.spacp"
P = 6  # patch side of the tiny models
# the commands that take the default predictor's options
PREDICTOR_COMMANDS = (["fit", "--source", "a", "--target", "b", "-o", "m"],
                      ["demo", "--out", "o"],
                      ["experiment", "season-pairs", "--data", "d", "--out", "o"])


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


def _acp(**params):
    return AppearanceChangePredictor(random_state=0, **params).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=P)


@pytest.fixture(scope="module")
def one(route):
    return _acp().fit(list(route["summer"]), list(route["winter"]))


@pytest.fixture(scope="module")
def two(route):
    return _acp(n_vocabularies=2).fit(list(route["summer"]), list(route["winter"]))


def _words(acp, vocabulary, image):
    f = _features(acp.segmenter_, acp.descriptor_, Memory(None, verbose=0), image)
    return f.segmentation, vocabulary.predict(f)


# ------------------------------------------------------------------ the aligned patches
def _reference(acp, vocabulary, fallback, sources, targets):
    """The aligned patches in plain Python, superpixel by superpixel: the target image's
    bounding box cropped, resized to P x P (bilinear, cv2.resize), masked by the superpixel
    resized nearest (pixel-centre sampling), summed by source word, divided by the mask
    weights (a patch pixel no superpixel covered: the word's mean colour), unseen words
    their fallback's."""
    n = vocabulary.n_words_
    total, weight = np.zeros((n, P, P, 3)), np.zeros((n, P, P))
    for source, target in zip(sources, targets):
        seg, words = _words(acp, vocabulary, source)
        image = to_float_rgb(target)
        for k in range(seg.n_segments):
            r0, c0, r1, c1 = (int(v) for v in seg.bbox[k])
            crop = cv2.resize(image[r0:r1, c0:c1], (P, P), interpolation=cv2.INTER_LINEAR)
            rows = [r0 + (2 * j + 1) * (r1 - r0) // (2 * P) for j in range(P)]
            cols = [c0 + (2 * j + 1) * (c1 - c0) // (2 * P) for j in range(P)]
            mask = np.array([[float(seg.labels[r, c] == k) for c in cols] for r in rows])
            total[words[k]] += crop * mask[:, :, None]
            weight[words[k]] += mask
    out = np.zeros((n, P, P, 3))
    for a in range(n):
        mean = total[a].sum(axis=(0, 1)) / max(weight[a].sum(), 1e-12)
        for i in range(P):
            for j in range(P):
                out[a, i, j] = total[a, i, j] / weight[a, i, j] if weight[a, i, j] > 0 else mean
    return out[fallback]


def test_aligned_patches_are_the_target_frames_over_each_source_words_superpixels(route, two):
    S, W = list(route["summer"]), list(route["winter"])
    for k, (src, _, d) in enumerate(two._members()):
        table = two.aligned_patches_ if k == 0 else two.extra_aligned_patches_[k - 1]
        assert table.dtype == np.float32 and table.shape == (src.n_words_, P, P, 3)
        # cv2.resize against the library's remap (fixed-point bilinear weights): close
        np.testing.assert_allclose(table, _reference(two, src, d.source_fallback_, S, W),
                                   atol=5e-3)
    assert not np.array_equal(two.aligned_patches_, two.vocabulary_source_.word_patches_)


def test_aligned_patches_are_the_prototypes(route, one):
    """benchmarks/bench_translation_stages.py's ``aligned_table`` (the measurement the
    option came from) gives the very same table, and ``paint_with`` the same predictions."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        from bench_translation_stages import aligned_table, paint_with
    finally:
        sys.path.pop(0)
    S, W = list(route["summer"]), list(route["winter"])
    np.testing.assert_array_equal(aligned_table(one, S, W, n_jobs=1), one.aligned_patches_)
    expected = paint_with(one, S[:3], one.aligned_patches_)
    got = clone(one).set_params(painting="aligned")
    got.__dict__.update({k: v for k, v in one.__dict__.items() if k.endswith("_")})
    for a, b in zip(got.predict(S[:3]), expected):
        np.testing.assert_array_equal(a, b)


def test_unseen_source_words_take_their_fallbacks_aligned_patch(route, one, monkeypatch):
    """A word never seen paints its fallback word's aligned patch; a fallback of -1 (where
    the translation takes the overall target distribution) the mean aligned patch of all the
    training superpixels: the aligned patch of a one-word vocabulary."""
    sums = _PatchSums(3, 2)
    sums.add(np.array([0, 2]), np.arange(24.0).reshape(2, 12), np.ones((2, 4)))
    table = predictor_module._aligned_patches(sums, np.array([0, 0, -1]))
    np.testing.assert_array_equal(table[1], table[0])  # unseen 1 -> word 0
    np.testing.assert_allclose(table[2], (np.arange(12.0) + np.arange(12.0, 24)).reshape(
        2, 2, 3) / 2)  # -1: both superpixels' mean
    S, W = list(route["summer"]), list(route["winter"])
    real = predictor_module._aligned_patches

    def with_fallbacks(sums, fallback):  # as if word 1 were unseen (-> 2) and word 0 too (-1)
        fallback = np.array(fallback)
        fallback[0], fallback[1] = -1, 2
        return real(sums, fallback)

    monkeypatch.setattr(predictor_module, "_aligned_patches", with_fallbacks)
    patched = clone(one).fit(S, W)
    monkeypatch.undo()
    np.testing.assert_array_equal(patched.aligned_patches_[1], one.aligned_patches_[2])
    np.testing.assert_array_equal(patched.aligned_patches_[2:], one.aligned_patches_[2:])
    single = clone(one).set_params(vocabulary__n_words=1).fit(S, W)
    assert single.vocabulary_source_.n_words_ == 1
    np.testing.assert_allclose(patched.aligned_patches_[0], single.aligned_patches_[0],
                               rtol=1e-6, atol=1e-7)


# ------------------------------------------------------------------------ predictions
def test_aligned_predictions_paint_the_aligned_patches_averaged_over_members(route, two):
    acp = clone(two).set_params(painting="aligned")
    acp.__dict__.update({k: v for k, v in two.__dict__.items() if k.endswith("_")})
    queries = list(route["summer"][:3])
    tables = [two.aligned_patches_, *two.extra_aligned_patches_]
    for image, got in zip(queries, acp.predict(queries)):
        paintings = []
        for (src, _, _), table in zip(two._members(), tables):
            seg, words = _words(two, src, image)
            paintings.append(paint(seg, table, words))
        mean = (paintings[0] + paintings[1]) / np.float32(2)
        np.testing.assert_array_equal(got, from_float(mean, like=image, dither=True))
    # the mass is not used
    acp.set_params(dictionary__mass="wta")
    np.testing.assert_array_equal(acp.predict(queries[0]), acp.set_params(
        dictionary__mass=1.0).predict(queries[0]))


def test_the_default_painting_is_the_translation_bit_for_bit(route, two):
    """painting left unset, and "translation" set, predict what the mixed target word
    patches paint (today's behaviour); switching to "aligned" and back changes nothing."""
    assert AppearanceChangePredictor().painting == "translation"
    queries = list(route["summer"][:3])
    default = two.predict(queries)
    explicit = clone(two).set_params(painting="translation")
    explicit.__dict__.update({k: v for k, v in two.__dict__.items() if k.endswith("_")})
    mass = two.dictionary_.effective_mass(two._mass())
    for image, got, other in zip(queries, default, explicit.predict(queries)):
        np.testing.assert_array_equal(got, other)
        paintings = []
        for src, dst, d in two._members():
            T = d.translation_matrix(mass)
            flat = dst.word_patches_.reshape(len(dst.word_patches_), -1).astype(np.float64)
            mixed = np.asarray(T @ flat, np.float32).reshape((-1,) + dst.word_patches_.shape[1:])
            seg, words = _words(two, src, image)
            paintings.append(paint(seg, mixed, words))
        mean = (paintings[0] + paintings[1]) / np.float32(2)
        np.testing.assert_array_equal(got, from_float(mean, like=image, dither=True))
    two.set_params(painting="aligned")
    try:
        assert any(np.any(a != b) for a, b in zip(two.predict(queries), default))
    finally:
        two.set_params(painting="translation")
    for a, b in zip(two.predict(queries), default):
        np.testing.assert_array_equal(a, b)


def test_painting_is_read_at_prediction_time_and_checked(route, one):
    S, W = list(route["summer"]), list(route["winter"])
    acp = clone(one).set_params(painting="aligned").fit(S, W)
    aligned = acp.predict(S[0])
    translated = acp.set_params(painting="translation").predict(S[0])
    np.testing.assert_array_equal(translated, one.predict(S[0]))  # fit does not depend on it
    np.testing.assert_array_equal(acp.aligned_patches_, one.aligned_patches_)
    assert np.any(aligned != translated)
    for bad in ("Aligned", "mixed", None, 1):
        acp.set_params(painting=bad)
        # scikit-learn prints the options as a set: any order, by the hash seed
        with pytest.raises(InvalidParameterError, match=r"'painting' parameter .* among "
                           r"\{('(aligned|translation|calibrated)'(, )?){3}\}"):
            acp.predict(S[0])
        with pytest.raises(InvalidParameterError, match="'painting' parameter"):
            clone(acp).fit(S, W)


def test_painting_is_a_parameter_clone_and_grid_search_see(route, one):
    acp = _acp(painting="aligned")
    assert acp.get_params()["painting"] == "aligned" and clone(acp).painting == "aligned"
    S, W = list(route["summer"]), list(route["winter"])
    search = GridSearchCV(_acp(), {"painting": ["translation", "aligned"]}, cv=2).fit(S, W)
    assert [p["painting"] for p in search.cv_results_["params"]] == ["translation", "aligned"]
    assert np.all(np.isfinite(search.cv_results_["mean_test_score"]))


def test_the_inverse_refuses_the_aligned_painting(route, one):
    inv = one.inverse()
    assert inv.aligned_patches_ is None and inv.extra_aligned_patches_ == []
    inv.predict(route["winter"][0])  # the translation, as before
    with pytest.raises(ValueError, match=r"painting='aligned' needs the aligned patches.*"
                       r"inverse\(\).*fit it again"):
        inv.set_params(painting="aligned").predict(route["winter"][0])


@pytest.mark.parametrize("painting", ["aligned", "calibrated"])
def test_the_inverse_of_a_predictor_painting_aligned_paints_the_translation(route, two,
                                                                            painting):
    acp = with_params(two, painting=painting)
    inv = acp.inverse()
    assert inv.painting == "translation" and acp.painting == painting  # the original kept
    frame = route["winter"][0]
    np.testing.assert_array_equal(inv.predict(frame), with_params(two).inverse().predict(frame))


# ----------------------------------------------------------------------- model files
def test_aligned_patches_round_trip_through_a_model_file(route, two, tmp_path, capsys):
    acp = clone(two).set_params(painting="aligned")
    acp.__dict__.update({k: v for k, v in two.__dict__.items() if k.endswith("_")})
    path = spacp.save(acp, tmp_path / "m.spacp")
    loaded = spacp.load(path)
    assert loaded.painting == "aligned"
    np.testing.assert_array_equal(loaded.aligned_patches_, two.aligned_patches_)
    assert loaded.aligned_patches_.dtype == np.float32
    assert len(loaded.extra_aligned_patches_) == 1
    np.testing.assert_array_equal(loaded.extra_aligned_patches_[0], two.extra_aligned_patches_[0])
    queries = list(route["summer"][:2])
    for a, b in zip(loaded.predict(queries), acp.predict(queries)):
        np.testing.assert_array_equal(a, b)
    mapped = spacp.load(path, mmap_mode="r")
    np.testing.assert_array_equal(mapped.predict(queries[0]), acp.predict(queries[0]))
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"aligned_patches_: float32 array {two.aligned_patches_.shape[0]}x{P}x{P}x3" in out
    assert "extra_aligned_patches_: 1 arrays" in out
    assert ("predictions: mass not used, dither=True, 2 members averaged, "
            "painting='aligned'") in out


def test_a_file_from_before_the_aligned_patches_loads_and_refuses_aligned(route, two, tmp_path,
                                                                           capsys):
    from test_model_format import tampered

    # the committed file of spacp 0.1 (no painting, no members, no aligned patches)
    old = spacp.load(COMMITTED)
    assert old.painting == "translation" and old.aligned_patches_ is None
    assert old.extra_aligned_patches_ == []
    image = np.zeros((32, 64, 3), np.uint8)
    old.predict(image)
    with pytest.raises(ValueError, match=r"painting='aligned' needs the aligned patches.*"
                       r"model file written, before spacp computed them.*fit it again"):
        old.set_params(painting="aligned").predict(image)
    assert main(["info", str(COMMITTED)]) == 0
    assert "painting='translation'" in capsys.readouterr().out
    # a file of this version with the new state taken out: what 0.2 wrote before it
    path = spacp.save(two, tmp_path / "two.spacp")

    def drop(m, a):
        m["model"]["params"].pop("painting")
        for key in ("aligned_patches_", "extra_aligned_patches_"):
            m["model"]["state"].pop(key)
        for name in [n for n in m["arrays"] if "aligned_patches_" in n]:
            a.pop(m["arrays"].pop(name)["member"])

    before = spacp.load(tampered(path, tmp_path / "before.spacp", drop))
    assert before.painting == "translation" and before.aligned_patches_ is None
    queries = list(route["summer"][:2])
    for a, b in zip(before.predict(queries), two.predict(queries)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="fit it again"):
        before.set_params(painting="aligned").predict(queries)
    # a pickle of the predictor before the aligned patches existed
    state = {k: v for k, v in two.__dict__.items()
             if k not in ("painting", "aligned_patches_", "extra_aligned_patches_")}
    revived = AppearanceChangePredictor.__new__(AppearanceChangePredictor)
    revived.__setstate__(state)
    assert revived.painting == "translation" and revived.aligned_patches_ is None
    np.testing.assert_array_equal(revived.predict(queries[0]), two.predict(queries[0]))


def test_tampered_aligned_patches_are_refused(two, tmp_path):
    from test_model_format import tampered

    path = spacp.save(two, tmp_path / "two.spacp")

    def drop_extra(m, a):
        m["model"]["state"]["extra_aligned_patches_"]["arrays"].pop()

    def not_a_list(m, a):
        m["model"]["state"]["extra_aligned_patches_"] = {"arrays": {"array": "x"}}

    def first_gone(m, a):
        m["model"]["state"]["aligned_patches_"] = None

    def wrong_words(m, a):
        name = "model.extra_aligned_patches_[0]"
        a[m["arrays"][name]["member"]] = np.zeros((3, P, P, 3), np.float32)
        m["arrays"][name]["shape"] = [3, P, P, 3]

    def nan(m, a):
        arr = a["model.aligned_patches_.npy"].copy()
        arr[0, 0, 0, 0] = np.nan
        a["model.aligned_patches_.npy"] = arr

    for edit, message in ((drop_extra, "extra_aligned_patches_ holds 0 tables; "
                                       "n_vocabularies=2 needs 1"),
                          (not_a_list, "expected a list of arrays"),
                          (first_gone, "extra_aligned_patches_ holds 1 tables but "
                                       "aligned_patches_ is None"),
                          (wrong_words, r"extra_aligned_patches_\[0\] must be a float32 array "
                                        r"of shape \(\d+, 6, 6, 3\)"),
                          (nan, "aligned_patches_ holds NaN, inf or values outside")):
        with pytest.raises(spacp.ModelFileError, match=message):
            spacp.load(tampered(path, tmp_path / f"{edit.__name__}.spacp", edit))
    broken = clone(two)
    broken.__dict__.update({k: v for k, v in two.__dict__.items() if k.endswith("_")})
    broken.extra_aligned_patches_ = []
    with pytest.raises(ValueError, match="n_vocabularies=2 needs 1.*Nothing was written"):
        spacp.save(broken, tmp_path / "broken.spacp")


# ----------------------------------------------------------------------- command line
def test_the_command_line_takes_the_painting(cli_route, cli_model, tmp_path, capsys):
    parser = build_parser()
    from spacp.cli import _predictor_params

    for command in PREDICTOR_COMMANDS:
        args = parser.parse_args(command + ["--painting", "aligned"])
        assert _predictor_params(args) == {"painting": "aligned"}, command
        assert "painting" not in _predictor_params(parser.parse_args(command))
        with pytest.raises(SystemExit):
            parser.parse_args(command + ["--painting", "mixed"])
    out = tmp_path / "aligned.spacp"
    assert main(["fit", "--source", str(cli_route / "spring"), "--target",
                 str(cli_route / "winter"), "-o", str(out), "--n-superpixels", "60",
                 "--n-words", "16", "--painting", "aligned", "--quiet"]) == 0
    model = spacp.load(out)
    assert model.painting == "aligned" and model.aligned_patches_ is not None
    capsys.readouterr()
    # spacp predict --painting overrides the model's; the folder records which painting
    from spacp.datasets import load_sequence

    spring = load_sequence(cli_route / "spring")
    expected = spacp.load(cli_model).set_params(painting="aligned").predict(spring[:2])
    folder = tmp_path / "pred"
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--painting", "aligned", "--quiet"]) == 0
    written = load_sequence(folder)
    for a, b in zip(written[:2], expected):
        np.testing.assert_array_equal(a, b)
    record = json.loads((folder / ".spacp-predictions.json").read_text())
    assert record["painting"] == "aligned"
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--painting", "aligned", "--quiet"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    # the model's own painting (translation) did not make them: refused, not kept
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--quiet"]) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err


def test_a_predictions_folder_from_before_the_painting_is_the_translations(cli_route, cli_model,
                                                                          tmp_path, capsys):
    folder = tmp_path / "pred"
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--quiet"]) == 0
    manifest = folder / ".spacp-predictions.json"
    record = json.loads(manifest.read_text())
    assert record.pop("painting") == "translation"
    manifest.write_text(json.dumps(record))  # as spacp wrote it before the painting
    capsys.readouterr()
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--quiet"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    assert main(["predict", str(cli_model), str(cli_route / "spring"), str(folder),
                 "--painting", "aligned", "--quiet"]) == 2
