"""A hostile user's review of commit 1ee3543 (an aligned prediction folder's manifest leaves
out the translation mass, so it resumes under any ``--mass``) and of the folder code that
``spacp evaluate --model`` and ``spacp map --model`` share with ``spacp predict``. The
first tests say what went wrong before their fix; the others pin what the folder keeps
and refuses across paintings and masses."""

import json

import pytest

import spacp
from spacp.cli import main

MANIFEST = ".spacp-predictions.json"


def _outputs(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.suffix == ".png"}


def _identity(folder):
    return {k: v for k, v in json.loads((folder / MANIFEST).read_text()).items()
            if k != "outputs"}


@pytest.fixture(scope="module")
def aligned_model(cli_model, tmp_path_factory):
    """The model of ``cli_model`` with ``painting="aligned"`` in the file."""
    path = tmp_path_factory.mktemp("aligned_model") / "aligned.spacp"
    return spacp.save(spacp.load(cli_model).set_params(painting="aligned"), path)


def test_map_replaces_a_stale_predictions_folder_with_overwrite(cli_route, cli_model,
                                                                tmp_path, capsys):
    """Before: ``spacp map --model`` refused a predictions folder of another painting (or
    model) saying "OUT_DIR ... use --overwrite to replace them", but ``spacp map`` has no
    OUT_DIR and took no ``--overwrite`` (argparse: "unrecognized arguments"): the advice
    could not be followed, and a map rebuilt after refitting or repainting the model
    could only be had by deleting the folder by hand. ``--overwrite`` replaces them now,
    as ``spacp evaluate``'s does, and the message names ``--predictions``."""
    pred = tmp_path / "pred"
    spring = str(cli_route / "spring")
    assert main(["predict", str(cli_model), spring, str(pred), "--painting", "aligned",
                 "--quiet"]) == 0
    aligned = _outputs(pred)
    args = ["map", spring, "-o", str(tmp_path / "winter.map"), "--model", str(cli_model),
            "--predictions", str(pred), "--quiet"]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"--predictions {pred} already holds 24 of the outputs" in err
    assert "made by another model, mass, painting, source share or n_neighbors" in err and "OUT_DIR" not in err
    assert not (tmp_path / "winter.map").exists()
    assert _outputs(pred) == aligned  # refused: nothing replaced
    assert main(args + ["--overwrite"]) == 0
    assert "24 predicted, 0 kept" in capsys.readouterr().out
    assert _identity(pred)["painting"] == "translation" and "mass" in _identity(pred)
    assert _outputs(pred).keys() == aligned.keys() and _outputs(pred) != aligned
    assert main(args) == 0  # the map's own translations are kept on a rerun
    assert "0 predicted, 24 kept" in capsys.readouterr().out


def test_evaluate_names_its_predictions_option(cli_route, cli_model, tmp_path, capsys):
    """Before: ``spacp evaluate --model M --predictions DIR`` refused DIR's predictions of
    another painting as "OUT_DIR DIR already holds ...", naming an argument evaluate does
    not have; it names ``--predictions`` now."""
    pred = tmp_path / "pred"
    spring = str(cli_route / "spring")
    assert main(["predict", str(cli_model), spring, str(pred), "--painting", "aligned",
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries", spring,
                 "--model", str(cli_model), "--matcher", "brief-gist", "--predictions",
                 str(pred), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"--predictions {pred} already holds 24 of the outputs" in err
    assert "OUT_DIR" not in err


def test_an_aligned_folder_repainted_with_translation_records_the_mass(cli_route, cli_model,
                                                                      tmp_path, capsys):
    """Pinned: an aligned folder (no mass recorded) is no translation at any mass, with or
    without ``--mass``; ``--overwrite`` repaints it and records the mass, after which the
    aligned painting and another mass are refused, and the aligned painting's
    ``--overwrite`` drops the mass again."""
    out = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(out), "--quiet"]
    assert main(args + ["--painting", "aligned", "--mass", "0.5"]) == 0
    aligned = _outputs(out)
    assert "mass" not in _identity(out)
    for mass in ([], ["--mass", "0.5"], ["--mass", "1.0"], ["--mass", "wta"]):
        assert main(args + mass) == 2
        assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err
    assert _outputs(out) == aligned
    assert main(args + ["--mass", "0.5", "--overwrite"]) == 0
    assert _identity(out)["mass"] == 0.5 and _identity(out)["painting"] == "translation"
    translated = _outputs(out)
    assert translated != aligned
    for other in (["--painting", "aligned"], ["--painting", "aligned", "--mass", "0.5"],
                  ["--mass", "1.0"]):
        assert main(args + other) == 2
    capsys.readouterr()
    assert main(args + ["--mass", "0.5"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    assert _outputs(out) == translated
    assert main(args + ["--painting", "aligned", "--overwrite"]) == 0
    assert _identity(out)["painting"] == "aligned" and "mass" not in _identity(out)
    assert _outputs(out) == aligned  # the aligned painting does not depend on the mass


def test_manifests_written_before_the_change(cli_route, cli_model, tmp_path, capsys):
    """Pinned: an aligned folder's manifest written before 1ee3543 (it recorded the mass)
    resumes under the aligned painting at any mass but is no translation at the mass it
    recorded; an aligned manifest whose painting is taken out (read as a folder from before
    the painting: "translation") is no translation at any mass, as it records none."""
    out = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(out), "--quiet"]
    assert main(args + ["--painting", "aligned"]) == 0
    manifest = out / MANIFEST
    record = json.loads(manifest.read_text())
    manifest.write_text(json.dumps(dict(record, mass=0.5)))
    capsys.readouterr()
    assert main(args + ["--painting", "aligned", "--mass", "0.25"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    assert main(args + ["--mass", "0.5"]) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err
    record.pop("painting")
    manifest.write_text(json.dumps(record))
    for mass in ([], ["--mass", "1.0"], ["--mass", "0.5"], ["--mass", "wta"]):
        assert main(args + mass) == 2
        assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err


def test_evaluate_and_map_keep_what_predict_made_with_the_same_file(cli_route, cli_model,
                                                                  aligned_model, tmp_path,
                                                                  capsys):
    """Pinned: the folder ``spacp predict`` made with a model file whose painting is
    aligned, at any ``--mass``, is kept by ``spacp evaluate`` and ``spacp map`` with that
    file (they record and check the same identity); the same painting asked for on the
    command line with another file (``--painting aligned`` with the translation model)
    is another model's, refused."""
    spring = str(cli_route / "spring")
    pred = tmp_path / "pred"
    assert main(["predict", str(aligned_model), spring, str(pred), "--mass", "0.3",
                 "--quiet"]) == 0
    before = _outputs(pred)
    assert _identity(pred)["painting"] == "aligned" and "mass" not in _identity(pred)
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries", spring,
                 "--model", str(aligned_model), "--matcher", "brief-gist", "--predictions",
                 str(pred), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["map", spring, "-o", str(tmp_path / "w.map"), "--model",
                 str(aligned_model), "--predictions", str(pred), "--quiet"]) == 0
    assert "0 predicted, 24 kept" in capsys.readouterr().out
    assert _outputs(pred) == before
    other = tmp_path / "other"
    assert main(["predict", str(cli_model), spring, str(other), "--painting", "aligned",
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["map", spring, "-o", str(tmp_path / "o.map"), "--model",
                 str(aligned_model), "--predictions", str(other), "--quiet"]) == 2
    assert "made by another model, mass, painting, source share or n_neighbors" in capsys.readouterr().err


def test_map_refuses_a_predictions_folder_holding_other_images(cli_route, cli_model,
                                                               tmp_path, capsys):
    """Before: ``spacp map --model`` read its whole predictions folder back, so an image
    there that is not a prediction of the database (a corrupt one, say) stopped it with a
    decode error after every frame had been predicted, where ``spacp evaluate`` refuses such
    a folder before any work, naming the image. Now map refuses it the same way, with no
    prediction written and no map."""
    pred = tmp_path / "pred"
    pred.mkdir()
    (pred / "zz-notes.png").write_bytes(b"not a png")
    spring = str(cli_route / "spring")
    args = ["map", spring, "-o", str(tmp_path / "winter.map"), "--model", str(cli_model),
            "--predictions", str(pred), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"--predictions {pred} holds images that are not predictions" in err
    assert "zz-notes.png" in err
    assert not (tmp_path / "winter.map").exists()
    assert sorted(p.name for p in pred.iterdir()) == ["zz-notes.png"]
