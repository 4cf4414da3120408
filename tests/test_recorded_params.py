"""What the predictions folder and ``spacp evaluate --model`` record of the painting's
parameters: the mass the painting read and the source share, as the floats they mean.
Each test says what went wrong before."""

import json

import numpy as np
import pytest

import spacp
from spacp._prediction_folder import predict_folder
from spacp.cli import main
from spacp.datasets import load_sequence

from helpers import with_params

MANIFEST = ".spacp-predictions.json"


def _identity(folder):
    return {k: v for k, v in json.loads((folder / MANIFEST).read_text()).items()
            if k != "outputs"}


def test_numpy_scalars_are_recorded_as_floats(model, cli_model, cli_route, tmp_path):
    """Before: ``dictionary__mass=np.float32(0.75)`` (a value read from a numpy array, as a
    grid search's may be) passed every check, then ``predict_folder`` failed writing its
    manifest, deep inside ``json``: "Object of type float32 is not JSON serializable",
    with the folder made and nothing predicted. Now the mass is recorded as the float the
    painting reads, and the folder resumes under the same mass given as a Python float."""
    out = tmp_path / "pred"
    acp = with_params(model, dictionary__mass=np.float32(0.75),
                      source_share=np.float32(0.25))
    predict_folder(acp, cli_model, cli_route / "spring", out, quiet=True)
    identity = _identity(out)
    assert identity["mass"] == 0.75 and type(identity["mass"]) is float
    assert identity["source_share"] == 0.25
    outputs = {p.name: p.read_bytes() for p in out.glob("*.png")}
    assert len(outputs) == 24
    # the same parameters as plain floats: the folder is this model's, nothing redone
    again = with_params(model, dictionary__mass=0.75, source_share=0.25)
    written, kept, _ = predict_folder(again, cli_model, cli_route / "spring", out,
                                      quiet=True)
    assert (written, kept) == (0, 24)
    assert {p.name: p.read_bytes() for p in out.glob("*.png")} == outputs


def test_a_negative_zero_share_is_recorded_as_zero(model, cli_model, cli_route, tmp_path):
    """Before: ``source_share=-0.0`` was recorded as ``-0.0`` in the manifest."""
    out = tmp_path / "pred"
    predict_folder(with_params(model, source_share=-0.0), cli_model, cli_route / "spring",
                   out, quiet=True)
    text = (out / MANIFEST).read_text()
    assert '"source_share": 0.0' in text and "-0.0" not in text


@pytest.mark.parametrize("painting, mass, recorded", [
    ("translation", 0.5, 0.5), ("translation", "wta", "wta"), ("translation", 1, 1.0),
    ("calibrated", 0.75, 0.75), ("aligned", 0.5, None)])
def test_evaluate_records_the_mass(model, cli_route, tmp_path, painting, mass, recorded):
    """Before: ``spacp evaluate --model``'s JSON recorded the painting and the source
    share, but not the translation mass, the third parameter read at prediction time: two
    results of one model file at two masses (set with ``spacp predict --mass`` and saved)
    could not be told apart but by the file's SHA-256. The mass the painting read is
    recorded now (None under the aligned painting, which reads none)."""
    path = spacp.save(with_params(model, painting=painting, dictionary__mass=mass),
                      tmp_path / "m.spacp")
    out = tmp_path / "result.json"
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--model", str(path), "--matcher", "brief-gist",
                 "--predictions", str(tmp_path / "pred"), "--out", str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    assert result["mass"] == recorded and type(result["mass"]) is type(recorded)
    assert result["painting"] == painting


@pytest.mark.parametrize("painting", ["aligned", "calibrated"])
def test_aligned_patches_set_to_nan_are_refused_at_predict(model, cli_route, painting):
    """Before: aligned patches holding NaN (set by hand in memory) were refused by
    ``save`` and ``load`` but painted by ``predict``: NaN became whatever the cast to uint8
    made of it, a silent wrong prediction. ``predict`` refuses them now, naming them."""
    frame = load_sequence(cli_route / "spring")[0]
    acp = with_params(model, painting=painting)
    acp.predict(frame)  # finite: painted
    bad = acp.extra_aligned_patches_[0].copy()
    bad[3, 0, 0, 1] = np.nan
    acp.extra_aligned_patches_ = [bad] + list(acp.extra_aligned_patches_[1:])
    with pytest.raises(ValueError, match=r"extra_aligned_patches_\[0\] holds NaN, inf or values outside"):
        acp.predict(frame)
    assert np.isnan(acp.extra_aligned_patches_[0][3, 0, 0, 1])  # untouched


@pytest.mark.parametrize("mass", [True, 2.0, "soft"])
def test_a_mass_no_model_file_holds_is_refused_under_the_aligned_painting(model, cli_route,
                                                                          mass):
    """Before: under ``painting="aligned"`` (which reads no mass) ``predict`` painted with
    ``dictionary__mass=True``, 2.0 or "soft" where ``save`` refused them and the other
    paintings refused them at ``predict``; the CHANGELOG said a bool mass is refused by
    ``predict``. It is refused under every painting now."""
    frame = load_sequence(cli_route / "spring")[0]
    with pytest.raises(ValueError, match="mass must be a float in"):
        with_params(model, painting="aligned", dictionary__mass=mass).predict(frame)
    with_params(model, painting="aligned", dictionary__mass="wta").predict(frame)
