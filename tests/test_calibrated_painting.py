"""``AppearanceChangePredictor(painting="calibrated")``: the translation calibrated to the
aligned patches, every source word's aligned patch times the ratio of its mixed target
patch under the mass to its mixed target patch under mass 1.0 (docs/sp_acp.md,
"Calibrated painting")."""

import json

import numpy as np
import pytest
from joblib import Memory

import spacp
from spacp import AppearanceChangePredictor
from spacp._image_features import _features
from spacp._io import write_image
from spacp._pixels import from_float
from spacp.cli import build_parser, main
from spacp.datasets import load_sequence, make_route
from spacp.synthesis import paint

from helpers import with_params

P = 6


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


@pytest.fixture(scope="module")
def two(route):
    return AppearanceChangePredictor(random_state=0, n_vocabularies=2).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=P).fit(
        list(route["summer"]), list(route["winter"]))


def _mixed(dictionary, target, mass):
    """The mixed target patch of every source word, in float64 from the translation
    matrix (an independent computation of what the translation paints)."""
    T = dictionary.translation_matrix(mass)
    flat = target.word_patches_.reshape(len(target.word_patches_), -1).astype(np.float64)
    return (T @ flat).reshape((-1,) + target.word_patches_.shape[1:])


def _reference(model, image, mass):
    """The calibrated prediction of ``image`` in plain numpy (float64 tables): every
    member's aligned patch times (mix under ``mass`` + 1/255) / (mix under 1.0 + 1/255),
    clipped to [0, 1], painted by the member's words, the members averaged."""
    tables = [model.aligned_patches_, *model.extra_aligned_patches_]
    paintings = []
    for (src, dst, d), aligned in zip(model._members(), tables):
        ratio = (_mixed(d, dst, mass) + 1 / 255) / (_mixed(d, dst, 1.0) + 1 / 255)
        table = np.clip(aligned.astype(np.float64) * ratio, 0, 1).astype(np.float32)
        f = _features(model.segmenter_, model.descriptor_, Memory(None, verbose=0), image)
        paintings.append(paint(f.segmentation, table, src.predict(f)))
    return sum(paintings[1:], paintings[0]) / np.float32(len(paintings))


@pytest.mark.parametrize("mass", [0.5, "wta"])
def test_calibrated_predictions_are_the_aligned_patches_times_the_masss_ratio(route, two, mass):
    acp = with_params(two, painting="calibrated", dictionary__mass=mass)
    floats = [np.asarray(x, np.float32) / 255 for x in route["summer"][:3]]
    for image, got in zip(floats, acp.predict(floats)):
        # float32 against the float64 reference: a few ulps
        np.testing.assert_allclose(got, _reference(two, image, mass), atol=2e-6)
    # and the uint8 predictions are the float ones dithered
    image = route["summer"][0]
    np.testing.assert_array_equal(
        acp.predict(image), from_float(acp.predict(np.asarray(image, np.float32) / 255),
                                       like=image, dither=True))


def test_at_mass_one_it_is_the_aligned_painting_bit_for_bit(route, two):
    queries = list(route["summer"][:3])
    aligned = with_params(two, painting="aligned").predict(queries)
    calibrated = with_params(two, painting="calibrated", dictionary__mass=1.0).predict(queries)
    for a, c in zip(aligned, calibrated):
        np.testing.assert_array_equal(a, c)


def test_below_mass_one_it_is_neither_the_translation_nor_the_aligned_painting(route, two):
    queries = list(route["summer"][:3])
    calibrated = with_params(two, painting="calibrated", dictionary__mass=0.5).predict(queries)
    for other in (with_params(two, painting="aligned"),
                  with_params(two, painting="translation", dictionary__mass=0.5)):
        assert any(np.any(a != b) for a, b in zip(calibrated, other.predict(queries)))
    # the mass is read at prediction time: another mass, another prediction
    wta = with_params(two, painting="calibrated", dictionary__mass="wta").predict(queries)
    assert any(np.any(a != b) for a, b in zip(calibrated, wta))


def test_the_tables_follow_replaced_aligned_patches(route, two):
    acp = with_params(two, painting="calibrated", dictionary__mass=0.5)
    image = route["summer"][0]
    before = acp.predict(image)
    acp.aligned_patches_ = np.clip(two.aligned_patches_ * np.float32(0.5), 0, 1)
    after = acp.predict(image)
    assert np.any(after != before)
    np.testing.assert_array_equal(after, from_float(
        _reference(acp, np.asarray(image, np.float32) / 255, 0.5), like=image, dither=True))


def test_the_inverse_refuses_the_calibrated_painting(route, two):
    inv = two.inverse()
    with pytest.raises(ValueError, match=r"painting='calibrated' needs the aligned patches.*"
                       r"inverse\(\).*fit it again to paint calibrated"):
        inv.set_params(painting="calibrated").predict(route["winter"][0])


def test_a_model_file_keeps_the_calibrated_painting(route, two, tmp_path, capsys):
    acp = with_params(two, painting="calibrated", dictionary__mass=0.5)
    path = spacp.save(acp, tmp_path / "m.spacp")
    loaded = spacp.load(path)
    assert loaded.painting == "calibrated"
    queries = list(route["summer"][:2])
    for a, b in zip(loaded.predict(queries), acp.predict(queries)):
        np.testing.assert_array_equal(a, b)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "predictions: mass=0.5 (dictionary's), dither=True, 2 members averaged" in out
    assert "painting='calibrated'" in out


def test_the_command_line_takes_the_calibrated_painting(route, two, tmp_path, capsys):
    parser = build_parser()
    from spacp.cli import _predictor_params

    for command in (["fit", "--source", "a", "--target", "b", "-o", "m"], ["demo", "--out", "o"]):
        args = parser.parse_args(command + ["--painting", "calibrated"])
        assert _predictor_params(args) == {"painting": "calibrated"}
    model = spacp.save(with_params(two, dictionary__mass=0.5), tmp_path / "m.spacp")
    src = tmp_path / "summer"
    src.mkdir()
    for i, image in enumerate(route["summer"][:2]):
        write_image(src / f"{i:03d}.png", image)
    folder = tmp_path / "pred"
    assert main(["predict", str(model), str(src), str(folder), "--painting", "calibrated",
                 "--quiet"]) == 0
    expected = with_params(two, painting="calibrated", dictionary__mass=0.5).predict(
        load_sequence(src))
    for a, b in zip(load_sequence(folder), expected):
        np.testing.assert_array_equal(a, b)
    record = json.loads((folder / ".spacp-predictions.json").read_text())
    assert record["painting"] == "calibrated" and record["mass"] == 0.5
    # the translation did not make them: refused, not kept
    assert main(["predict", str(model), str(src), str(folder), "--quiet"]) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err
