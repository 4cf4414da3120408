"""A hostile user's review of ``AppearanceChangePredictor(painting="aligned")`` (commit
7426522: the aligned patches, their model-file fields and ``--painting`` on the command
line): each test says what went wrong before its fix."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_model_format import tampered

import spacp
from spacp import AppearanceChangePredictor
from spacp.cli import main
from spacp.datasets import make_route

from helpers import with_params

COMMITTED = Path(__file__).resolve().parent / "data" / "model-format-1.spacp"
MANIFEST = ".spacp-predictions.json"


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=6, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


@pytest.fixture(scope="module")
def aligned(route):
    return AppearanceChangePredictor(random_state=0, painting="aligned").set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=6).fit(
        list(route["summer"]), list(route["winter"]))


def test_predict_aligned_with_a_model_without_aligned_patches_leaves_no_folder(cli_route,
                                                                             tmp_path, capsys):
    """Before: ``spacp predict OLD.spacp IN OUT --painting aligned`` refused only inside the
    first batch, after it had made ``OUT`` and written a manifest of pending entries into
    it: the refused run left a folder behind."""
    out = tmp_path / "pred"
    assert main(["predict", str(COMMITTED), str(cli_route / "spring"), str(out),
                 "--painting", "aligned", "--quiet"]) == 2
    assert "painting='aligned' needs the aligned patches" in capsys.readouterr().err
    assert not out.exists()


def test_a_refused_aligned_run_keeps_the_folders_translations(cli_route, tmp_path, capsys):
    """Before: the refused ``--painting aligned --overwrite`` run rewrote the manifest of a
    folder of valid translations under its own identity (its first batch pending, the
    earlier run's done entries dropped), so the very next translation run refused every
    prediction it had made itself ("not predicted by spacp from these inputs")."""
    out = tmp_path / "pred"
    args = ["predict", str(COMMITTED), str(cli_route / "spring"), str(out), "--quiet"]
    assert main(args) == 0
    manifest = (out / MANIFEST).read_text()
    capsys.readouterr()
    for extra in ([], ["--overwrite"]):
        assert main(args + ["--painting", "aligned"] + extra) == 2
        assert (out / MANIFEST).read_text() == manifest
    assert main(args) == 0
    assert "(24 already there" in capsys.readouterr().out


def test_a_folder_of_the_other_painting_is_refused_naming_the_painting(cli_route, cli_model,
                                                                      tmp_path, capsys):
    """Before: continuing a folder predicted with ``--painting aligned`` without it was
    refused as "made by another model or mass": the one thing that differed, the
    painting, was not named."""
    out = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(out), "--quiet"]
    assert main(args + ["--painting", "aligned"]) == 0
    capsys.readouterr()
    assert main(args) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err


def test_evaluate_records_the_painting(cli_route, cli_model, tmp_path):
    """Before: ``spacp evaluate --model`` recorded in its JSON the model's ``dither`` and
    ``n_vocabularies`` (both change what is matched) but not its ``painting``: the
    results of an aligned model read as those of the paper's translation."""
    model = spacp.load(cli_model).set_params(painting="aligned")
    path = spacp.save(model, tmp_path / "aligned.spacp")
    out = tmp_path / "result.json"
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--model", str(path), "--matcher", "brief-gist",
                 "--predictions", str(tmp_path / "pred"), "--out", str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    assert result["painting"] == "aligned"
    record = json.loads((tmp_path / "pred" / MANIFEST).read_text())
    assert record["painting"] == "aligned"


def test_info_says_when_the_aligned_painting_has_no_patches(route, aligned, tmp_path, capsys):
    """Before: ``spacp info`` of a saved model painting "aligned" without aligned patches
    (an ``inverse()`` set to paint aligned) printed ``painting='aligned'`` like any aligned
    model, while every prediction from the file was refused."""
    plain = aligned.inverse()  # it paints the translation: info says so, with no note
    assert plain.painting == "translation" and plain.aligned_patches_ is None
    assert main(["info", str(spacp.save(plain, tmp_path / "plain.spacp"))]) == 0
    assert capsys.readouterr().out.rstrip().endswith("painting='translation'")
    inv = aligned.inverse().set_params(painting="aligned")
    with pytest.raises(ValueError, match=r"needs the aligned patches.*inverse\(\)"):
        inv.predict(route["winter"][0])
    path = spacp.save(inv, tmp_path / "inverse.spacp")
    assert main(["info", str(path)]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("predictions:")]
    assert line == ["predictions: mass not used, dither=True, 1 member, painting='aligned' "
                    "(but the file holds no aligned patches: predicting refuses it; `spacp "
                    "predict --painting translation` predicts)"]
    assert main(["info", str(spacp.save(aligned, tmp_path / "aligned.spacp"))]) == 0
    assert capsys.readouterr().out.rstrip().endswith("painting='aligned'")


def test_a_wrong_channel_count_is_named_plainly(aligned, tmp_path):
    """Before: an aligned patch table of 4 channels was refused with "expected (n_aligned_
    words, aligned_patch_size, aligned_patch_size, 3) with 3=3", a literal dimension
    printed as if it were a symbol bound to itself."""
    path = spacp.save(aligned, tmp_path / "m.spacp")

    def four(m, a):
        name = "model.aligned_patches_"
        arr = np.zeros(aligned.aligned_patches_.shape[:3] + (4,), np.float32)
        a[m["arrays"][name]["member"]] = arr
        m["arrays"][name]["shape"] = list(arr.shape)

    with pytest.raises(spacp.ModelFileError, match=r"model\.aligned_patches_ has shape "
                       r"\(8, 6, 6, 4\); expected \(n_aligned_words, aligned_patch_size, "
                       r"aligned_patch_size, 3\)$"):
        spacp.load(tampered(path, tmp_path / "four.spacp", four))


@pytest.mark.parametrize("extra", [None, (), "x"])
def test_extra_aligned_patches_of_another_kind_are_refused_naming_it(route, aligned, tmp_path,
                                                                    extra):
    """Before: ``extra_aligned_patches_`` set to None (or a string) beside a None
    ``aligned_patches_`` failed in ``len()`` with a bare TypeError, in ``predict`` and in
    ``spacp.save`` (which turns only ValueErrors into its "Nothing was written" message);
    a tuple was "holds tuple tables"."""
    acp = with_params(aligned)
    acp.extra_aligned_patches_ = extra
    for first in (None, aligned.aligned_patches_):
        acp.aligned_patches_ = first
        with pytest.raises(ValueError, match="extra_aligned_patches_ must be a list of "
                           f"arrays, got a {type(extra).__name__}"):
            acp.predict(route["summer"][0])
        with pytest.raises(ValueError, match="extra_aligned_patches_ must be a list.*"
                           "Nothing was written"):
            spacp.save(acp, tmp_path / "m.spacp")
    assert not (tmp_path / "m.spacp").exists()



def test_an_aligned_folder_resumes_under_another_mass(cli_route, cli_model, tmp_path, capsys):
    """Before: the manifest of a folder painted ``--painting aligned`` recorded the
    translation mass, which that painting never reads, so resuming it with another
    ``--mass`` refused every prediction as "made by another model, mass or painting". The
    translation painting's folder still records (and checks) its mass."""
    out = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(out), "--quiet"]
    assert main(args + ["--painting", "aligned", "--mass", "0.5"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.name != MANIFEST}
    assert "mass" not in json.loads((out / MANIFEST).read_text())
    capsys.readouterr()
    assert main(args + ["--painting", "aligned", "--mass", "1.0"]) == 0
    assert f"({len(before)} already there" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != MANIFEST} == before
    translated = tmp_path / "translated"
    targs = ["predict", str(cli_model), str(cli_route / "spring"), str(translated), "--quiet"]
    assert main(targs + ["--mass", "0.5"]) == 0
    assert json.loads((translated / MANIFEST).read_text())["mass"] == 0.5
    capsys.readouterr()
    assert main(targs + ["--mass", "1.0"]) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err
