"""``AppearanceChangePredictor(source_share=s)``: every superpixel painted with
``(1 - s) * painting + s * its source word's own patch`` (docs/sp_acp.md, "The source
word's share")."""

import json

import numpy as np
import pytest
import test_aligned_painting as _aligned
from joblib import Memory
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import AppearanceChangePredictor
from spacp._image_features import _features
from spacp._pixels import from_float
from spacp.cli import build_parser, main
from spacp.datasets import load_sequence
from spacp.synthesis import paint

from helpers import with_params

# the aligned painting's tests' route and tiny fitted models (two members, P x P patches)
P, _acp = _aligned.P, _aligned._acp
route, two = _aligned.route, _aligned.two  # fixtures


def _reference(acp, image, share, painting):
    """The prediction in plain steps: each member's painting table and its source words'
    patches mixed with numpy, painted, averaged over the members, dithered."""
    f = _features(acp.segmenter_, acp.descriptor_, Memory(None, verbose=0), image)
    mass = acp.dictionary_.effective_mass(acp._mass())
    aligned = [acp.aligned_patches_, *acp.extra_aligned_patches_]
    paintings = []
    for k, (src, dst, d) in enumerate(acp._members()):
        if painting == "aligned":
            table = aligned[k]
        else:
            flat = dst.word_patches_.reshape(len(dst.word_patches_), -1).astype(np.float64)
            table = np.asarray(d.translation_matrix(mass) @ flat, np.float32).reshape(
                (-1,) + dst.word_patches_.shape[1:])
        mixed = (np.float32(1 - share) * table + np.float32(share) * src.word_patches_)
        paintings.append(paint(f.segmentation, mixed.astype(np.float32), src.predict(f)))
    mean = sum(paintings[1:], paintings[0]) / np.float32(len(paintings))
    return from_float(mean, like=image, dither=acp.dither)


@pytest.mark.parametrize("painting", ["translation", "aligned"])
@pytest.mark.parametrize("share", [0.0, 0.25, 0.6, 1.0])
def test_the_share_mixes_each_members_source_word_patches_in(route, two, painting, share):
    acp = with_params(two, painting=painting, source_share=share)
    queries = list(route["summer"][:3])
    for image, got in zip(queries, acp.predict(queries)):
        np.testing.assert_array_equal(got, _reference(acp, image, share, painting))


def test_share_0_is_the_painting_and_share_1_the_word_images_bit_for_bit(route, two):
    queries = list(route["summer"][:3])
    assert AppearanceChangePredictor().source_share == 0.0
    for painting in ("translation", "aligned"):
        base = with_params(two, painting=painting)
        zero = with_params(two, painting=painting, source_share=0.0)
        one = with_params(two, painting=painting, source_share=1.0)
        words = two.word_images(queries)
        for a, b, c, w in zip(base.predict(queries), zero.predict(queries),
                              one.predict(queries), words):
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(c, w)
            assert np.any(a != w)


def test_the_share_is_linear_in_float_predictions(route, two):
    """Float images are not dithered: the prediction is the mix of the painting's and the
    word images' float predictions."""
    queries = [np.asarray(x, np.float32) / 255 for x in route["summer"][:2]]
    words = two.word_images(queries)
    for painting in ("translation", "aligned"):
        base = with_params(two, painting=painting).predict(queries)
        mixed = with_params(two, painting=painting, source_share=0.3).predict(queries)
        for b, m, w in zip(base, mixed, words):
            assert m.dtype == np.float32
            np.testing.assert_allclose(m, 0.7 * b + 0.3 * w, atol=1e-6)
            assert np.abs(m - b).max() > 1e-3


def test_the_share_is_read_at_prediction_time_and_checked(route, two):
    S, W = list(route["summer"]), list(route["winter"])
    acp = with_params(two)
    before = acp.predict(S[0])
    acp.set_params(source_share=0.5)
    assert np.any(acp.predict(S[0]) != before)  # no refit needed
    for bad in (-0.1, 1.5, np.nan, "0.5", None):
        acp.set_params(source_share=bad)
        with pytest.raises(InvalidParameterError, match="'source_share' parameter"):
            acp.predict(S[0])
        with pytest.raises(InvalidParameterError, match="'source_share' parameter"):
            clone(acp).fit(S, W)
    acp.set_params(source_share=0.0)
    np.testing.assert_array_equal(acp.predict(S[0]), before)
    # fit does not depend on it
    fitted = clone(two).set_params(source_share=0.5).fit(S, W)
    np.testing.assert_array_equal(fitted.set_params(source_share=0.0).predict(S[0]), before)


def test_a_source_vocabulary_without_matching_patches_is_refused(route, two):
    acp = with_params(two, source_share=0.5)
    broken = clone(two.extra_vocabularies_source_[0])
    broken.__dict__.update(two.extra_vocabularies_source_[0].__dict__)
    broken.word_patches_ = broken.word_patches_[:, :3]
    acp.extra_vocabularies_source_ = [broken]
    with pytest.raises(ValueError, match=r"source_share=0.5 .* extra_vocabularies_source_\[0\] "
                       r"holds word_patches_ of shape"):
        acp.predict(route["summer"][0])
    acp.set_params(source_share=0.0)
    acp.predict(route["summer"][0])  # not read at 0


def test_the_share_is_a_parameter_clone_grid_search_and_model_files_see(route, two, tmp_path,
                                                                        capsys):
    acp = _acp(source_share=0.25)
    assert acp.get_params()["source_share"] == 0.25 and clone(acp).source_share == 0.25
    S, W = list(route["summer"]), list(route["winter"])
    search = GridSearchCV(_acp(), {"source_share": [0.0, 0.5]}, cv=2).fit(S, W)
    assert [p["source_share"] for p in search.cv_results_["params"]] == [0.0, 0.5]
    model = with_params(two, source_share=0.25)
    path = spacp.save(model, tmp_path / "m.spacp")
    loaded = spacp.load(path)
    assert loaded.source_share == 0.25
    np.testing.assert_array_equal(loaded.predict(S[0]), model.predict(S[0]))
    assert main(["info", str(path)]) == 0
    assert "painting='translation', source_share=0.25" in capsys.readouterr().out
    assert spacp.load(spacp.save(with_params(two), tmp_path / "z.spacp")).source_share == 0.0


def test_a_model_file_from_before_the_share_predicts_the_painting_alone(two, tmp_path):
    from test_model_format import tampered

    path = spacp.save(with_params(two), tmp_path / "m.spacp")

    def drop(manifest, arrays):
        manifest["model"]["params"].pop("source_share")

    old = spacp.load(tampered(path, tmp_path / "old.spacp", drop))
    assert old.source_share == 0.0


# ----------------------------------------------------------------------- command line
def test_the_command_line_takes_the_share(cli_route, cli_model, tmp_path, capsys):
    parser = build_parser()
    from spacp.cli import _predictor_params

    for command in _aligned.PREDICTOR_COMMANDS:
        args = parser.parse_args(command + ["--source-share", "0.25"])
        assert _predictor_params(args) == {"source_share": 0.25}, command
        assert "source_share" not in _predictor_params(parser.parse_args(command))
        for bad in ("1.5", "-0.1", "nan", "half"):
            with pytest.raises(SystemExit):
                parser.parse_args(command + ["--source-share", bad])
    out = tmp_path / "shared.spacp"
    assert main(["fit", "--source", str(cli_route / "spring"), "--target",
                 str(cli_route / "winter"), "-o", str(out), "--n-superpixels", "60",
                 "--n-words", "16", "--source-share", "0.25", "--quiet"]) == 0
    assert spacp.load(out).source_share == 0.25
    capsys.readouterr()
    # spacp predict --source-share overrides the model's; the folder records the share
    spring = load_sequence(cli_route / "spring")
    expected = spacp.load(cli_model).set_params(source_share=0.5).predict(spring[:2])
    folder = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(folder), "--quiet"]
    assert main(args + ["--source-share", "0.5"]) == 0
    for a, b in zip(load_sequence(folder)[:2], expected):
        np.testing.assert_array_equal(a, b)
    assert json.loads((folder / ".spacp-predictions.json").read_text())["source_share"] == 0.5
    assert main(args + ["--source-share", "0.5"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    # the model's own share (0) did not make them: refused, not kept
    assert main(args) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0
    assert json.loads((folder / ".spacp-predictions.json").read_text())["source_share"] == 0.0


def test_a_predictions_folder_from_before_the_share_is_share_0(cli_route, cli_model, tmp_path,
                                                               capsys):
    folder = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(folder), "--quiet"]
    assert main(args) == 0
    manifest = folder / ".spacp-predictions.json"
    record = json.loads(manifest.read_text())
    assert record.pop("source_share") == 0.0
    manifest.write_text(json.dumps(record))  # as spacp wrote it before the share
    capsys.readouterr()
    assert main(args) == 0
    assert "(24 already there" in capsys.readouterr().out
    assert main(args + ["--source-share", "0.25"]) == 2
    assert "source share" in capsys.readouterr().err


def test_evaluate_predicts_with_and_records_the_files_share(cli_route, cli_model, tmp_path):
    from spacp._prediction_folder import MANIFEST

    model = spacp.load(cli_model).set_params(source_share=0.4)
    path = spacp.save(model, tmp_path / "shared.spacp")
    out = tmp_path / "result.json"
    pred = tmp_path / "pred"
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--model", str(path), "--matcher", "brief-gist",
                 "--predictions", str(pred), "--out", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["source_share"] == 0.4
    assert json.loads((pred / MANIFEST).read_text())["source_share"] == 0.4
    spring = load_sequence(cli_route / "spring")
    written = load_sequence(pred)
    np.testing.assert_array_equal(written[0], model.predict(spring[0]))


def test_the_mixed_tables_are_made_once_and_never_stale(route, two, monkeypatch):
    """A robot predicts one frame at a time: the share's mix of every member's tables is
    made once for the same share and arrays, and again when any of them changes."""
    from spacp import predictor as predictor_module

    calls = []
    real = predictor_module._with_source_share
    monkeypatch.setattr(predictor_module, "_with_source_share",
                        lambda *a: calls.append(a[2]) or real(*a))
    acp = with_params(two, source_share=0.25)
    frames = list(route["summer"][:3])
    first = [acp.predict(f) for f in frames]
    assert calls == [0.25]
    acp.set_params(source_share=0.5)
    acp.predict(frames[0])
    acp.set_params(source_share=0.25)
    np.testing.assert_array_equal(acp.predict(frames[0]), first[0])
    assert calls == [0.25, 0.5, 0.25]
    # aligned tables replaced (not edited in place): mixed again, from the new arrays
    acp.set_params(painting="aligned")
    before = acp.predict(frames[0])
    acp.aligned_patches_ = np.ascontiguousarray(acp.aligned_patches_[:, ::-1])
    after = acp.predict(frames[0])
    assert len(calls) == 5 and np.any(after != before)
    np.testing.assert_array_equal(after, _reference(acp, frames[0], 0.25, "aligned"))
    # another mass makes other translation tables: mixed again
    acp.set_params(painting="translation", dictionary__mass=0.5)
    np.testing.assert_array_equal(acp.predict(frames[0]),
                                  _reference(acp, frames[0], 0.25, "translation"))
    assert len(calls) == 6
