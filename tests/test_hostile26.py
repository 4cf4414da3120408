"""A hostile user's review of the predictor options of ``spacp demo`` / ``spacp experiment``
with ``predictor={...}`` dicts (commit 45c2328) and of ``spacp info``'s ``predictions:``
line (commit fa12e2a): each test says what went wrong before its fix."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import spacp
from spacp import AppearanceChangePredictor, SuperpixelSegmenter
from spacp import _model_format as fmt
from spacp.cli import build_parser, main
from spacp.datasets import make_route
from spacp.experiments import ExperimentRun, parameter_sweep

_DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=30, image_size=(48, 85), conditions=("spring", "winter"),
                      random_state=0)


_BAD = [({"dictionary__mass": 2}, "'mass' parameter of TranslationDictionary"),
        ({"dictionary__mass": float("nan")}, "'mass' parameter"),
        ({"n_vocabularies": 0}, "'n_vocabularies' parameter"),
        ({"segmenter__n_segments": -1}, "'n_segments' parameter of SuperpixelSegmenter"),
        ({"vocabulary__n_words": 0}, "'n_words' parameter of HierarchicalVocabulary"),
        ({"vocabulary__n_words": 2.5}, "'n_words' parameter"),
        ({"dither": "yes"}, "'dither' parameter")]


@pytest.mark.parametrize("params, message", _BAD)
def test_a_bad_value_in_the_dict_is_refused_when_the_run_is_made(route, params, message,
                                                                 monkeypatch):
    """Before: ``ExperimentRun`` (and every experiment) took any value and failed in
    ``fit``: ``mass=2`` after every training image was segmented and described (13 s on a
    30-frame route), ``segmenter__n_segments=-1`` with "cannot convert float NaN to
    integer" and a numpy warning."""
    monkeypatch.setattr(AppearanceChangePredictor, "fit", lambda *a: pytest.fail("fitted"))
    with pytest.raises(ValueError, match=f"^predictor: The {message}"):
        ExperimentRun(route, None, "winter", 15, 0, params)


def test_fit_checks_every_stage_before_describing_an_image(route, monkeypatch):
    """Before: ``fit`` ran the segmenter and descriptor past their own checks (NaN error for
    ``n_segments=-1``) and checked the dictionary's mass only after describing every
    image."""
    S, W = list(route["spring"][:4]), list(route["winter"][:4])
    monkeypatch.setattr(AppearanceChangePredictor, "_describe",
                        lambda *a: pytest.fail("described the images first"))
    for params, message in (({"segmenter__n_segments": -1}, "n_segments"),
                            ({"dictionary__mass": 2}, "mass"),
                            ({"vocabulary__n_words": 0}, "n_words"),
                            ({"descriptor__color_bins": -3}, "color_bins")):
        with pytest.raises(ValueError, match=f"The '{message}' parameter"):
            AppearanceChangePredictor().set_params(**params).fit(S, W)


@pytest.mark.parametrize("predictor", [{"dictionary__mass": 2}, {"n_vocabulary": 1},
                                       {"verbose": 3}, [("n_vocabularies", 1)]])
def test_run_demo_refuses_a_bad_predictor_before_its_folder_or_a_frame(tmp_path, monkeypatch,
                                                                       predictor):
    """Before: ``run_demo`` made the report folder and loaded every frame, then refused an
    unknown name; a bad value only failed in the fit, leaving an empty report folder."""
    from spacp import demo

    monkeypatch.setattr(demo, "_load", lambda *a: pytest.fail("loaded the frames"))
    out = tmp_path / "report"
    with pytest.raises((ValueError, TypeError), match="predictor"):
        demo.run_demo(out=out, n_frames=40, image_size=(48, 85), quiet=True,
                      predictor=predictor)
    assert not out.exists()


def test_an_estimator_in_the_dict_is_not_modified(route):
    """Before: ``{"segmenter": seg, "segmenter__n_segments": 20}`` set 20 on the caller's
    own ``seg`` (``set_params`` on the object the dict holds)."""
    seg = SuperpixelSegmenter(n_segments=100)
    params = {"segmenter": seg, "segmenter__n_segments": 20}
    run = ExperimentRun(route, None, "winter", 15, 0, params)
    assert seg.n_segments == 100 and params["segmenter"] is seg
    assert run.predictor.segmenter.n_segments == 20 and run.predictor.segmenter is not seg


def test_a_stage_of_your_own_in_the_dict_takes_its_own_nested_parameters(route):
    """Before: nested names were checked against the default stages only, so
    ``{"segmenter": Mine(), "segmenter__k": 5}`` was refused ("segmenter__k is not a
    parameter"), which scikit-learn's ``set_params`` takes."""
    from sklearn.base import BaseEstimator

    class Mine(BaseEstimator):  # no _parameter_constraints: nothing of sklearn's to check
        def __init__(self, k=3):
            self.k = k

        def transform(self, X):
            return X

    run = ExperimentRun(route, None, "winter", 15, 0, {"segmenter": Mine(), "segmenter__k": 5})
    assert run.predictor.segmenter.k == 5
    with pytest.raises(ValueError, match="segmenter__k is not a parameter"):
        ExperimentRun(route, None, "winter", 15, 0, {"segmenter__k": 5})


def test_run_settings_in_the_dict_are_refused_where_the_run_replaces_them(route, tmp_path):
    """Before: a dict's ``verbose`` was always silently replaced by the run's (default 0),
    its ``n_jobs`` and ``memory`` whenever the run gave its own."""
    with pytest.raises(ValueError, match=r"verbose=2 in the dict, but the run sets verbose=0"):
        ExperimentRun(route, None, "winter", 15, 0, {"verbose": 2})
    with pytest.raises(ValueError, match=r"n_jobs=2 in the dict, but the run sets n_jobs=1"):
        ExperimentRun(route, None, "winter", 15, 0, {"n_jobs": 2}, n_jobs=1)
    with pytest.raises(ValueError, match=r"memory=.* in the dict, but the run sets memory="):
        ExperimentRun(route, None, "winter", 15, 0, {"memory": str(tmp_path / "a")},
                      memory=str(tmp_path / "b"))
    # where the run leaves them to the predictor, or agrees, the dict's are used
    p = ExperimentRun(route, None, "winter", 15, 0, {"n_jobs": 2, "verbose": 1,
                                                     "memory": str(tmp_path / "a")},
                      verbose=1).predictor
    assert (p.n_jobs, p.verbose, p.memory) == (2, 1, str(tmp_path / "a"))


def test_the_dicts_random_state_seeds_the_predictor(route):
    """Which wins was undocumented: the dict's ``random_state`` (now documented and
    kept)."""
    run = ExperimentRun(route, None, "winter", 15, 0, {"random_state": 7}, random_state=3)
    assert run.predictor.random_state == 7 and run.info()["predictor"]["random_state"] == 7
    assert "random_state`` wins" in ExperimentRun.__doc__


def test_the_report_names_every_parameter_the_dict_set(route):
    """Before: ``results.json`` (and every experiment's ``info``) listed ten chosen
    parameters: a run with ``{"descriptor__color_bins": 4}`` read like the default's."""
    default = ExperimentRun(route, None, "winter", 15, 0, None).info()["predictor"]
    assert set(default) == {"segmenter__n_segments", "segmenter__compactness",
                            "segmenter__backend", "vocabulary__n_words", "vocabulary__depth",
                            "dictionary__mass", "descriptor__include_y", "random_state",
                            "dither", "n_vocabularies", "painting",
                            "source_share", "still_threshold", "still_out_of",
                            "n_neighbors"}
    # the default's (painting, source_share, still_threshold, still_out_of: 0.2's)
    got = ExperimentRun(route, None, "winter", 15, 0, {"descriptor__color_bins": 4,
                                                       "vocabulary__max_iter": 7}).info()
    assert got["predictor"] == default | {"descriptor__color_bins": 4, "vocabulary__max_iter": 7}
    json.dumps(got)  # still plain JSON


def test_a_sweep_over_a_dict_predictor_keeps_the_dicts_settings_off_the_grid(route):
    """Fine before and after: the grid's values win, the dict's hold elsewhere."""
    table = parameter_sweep(route, train=15, matcher=spacp.place_recognition.SeqSLAM(ds=4),
                            predictor={"n_vocabularies": 1, "vocabulary__n_words": 16,
                                       "segmenter__n_segments": 40},
                            param_grid={"dictionary__mass": ["wta", 1.0]}, translate="queries")
    assert table.column("n_words") == [16, 16] and table.column("n_segments") == [40, 40]
    assert table.column("mass") == ["wta", 1.0]
    assert table.info["predictor"]["n_vocabularies"] == 1


def test_info_says_the_mass_and_dither_a_file_without_them_predicts_with(capsys):
    """Before: a predictor with ``dictionary=None`` printed ``mass=None`` (it predicts with
    the default dictionary's 1.0), and a file of spacp 0.1 ``dither=None`` (it loads with
    dither=False, as the line above it says)."""
    path = _DATA / "model-format-1.spacp"
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    model = spacp.load(path)
    assert (model._mass(), model.dither) == (1.0, False)
    assert out.endswith("predictions: mass=1.0 (the default dictionary's), dither=False, "
                        "1 member, painting='translation'\n")


def _rewrite(src, dst, edit):
    """``src`` with its manifest edited and resealed (what a tamperer can do)."""
    with zipfile.ZipFile(src) as zf:
        manifest = json.loads(zf.read(fmt.MANIFEST))
        arrays = {n: np.load(zf.open(n), allow_pickle=False) for n in zf.namelist()
                  if n != fmt.MANIFEST}
    edit(manifest)
    with open(dst, "w+b") as fh:
        fmt.write_archive(fh, manifest, arrays)
    with open(dst, "r+b") as fh:
        fmt.seal(fh)
    return dst


@pytest.mark.parametrize("edit", [
    lambda m: m["model"]["params"].update(dictionary={"estimator": {"class": "X"}}),
    lambda m: m["model"]["params"].update(dictionary={"estimator": "x"}),
    lambda m: m["model"]["params"].update(dictionary=[1]),
    lambda m: m["model"]["state"].update(extra_dictionaries_=[1]),
    lambda m: m["model"]["state"].update(extra_dictionaries_={"estimators": 3}),
    lambda m: m["model"].update(params=[1]),
])
def test_info_on_a_malformed_predictor_is_a_clear_error(tmp_path, capsys, edit):
    """Before: a ``dictionary`` parameter that is not a dictionary estimator (a list, an
    estimator without params) printed ``predictions: mass=None`` and exit 0 for a file
    ``spacp.load`` refuses; the other malformed trees were already a clear error."""
    src = tmp_path / "m.spacp"
    route = make_route(n_frames=4, image_size=(48, 85), conditions=("spring", "winter"),
                       random_state=0)
    spacp.save(AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=12, vocabulary__n_words=4, dictionary__mass=0.5).fit(
        list(route["spring"]), list(route["winter"])), src)
    assert main(["info", str(src)]) == 0
    assert "predictions: mass=0.5 (dictionary's), dither=True, 1 member" in capsys.readouterr().out
    bad = _rewrite(src, tmp_path / "bad.spacp", edit)
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "malformed" in err and "Traceback" not in err


@pytest.mark.parametrize("command", ["demo", "experiment", "fit"])
def test_the_predictor_options_read_well_in_the_help(command, capsys):
    """Before: ``--n-superpixels N_SUPERPIXELS``, ``--vocabularies VOCABULARIES`` (argparse's
    upper-cased names), where docs/cli.md writes N, M and K."""
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option in ("--n-superpixels N", "--n-words N", "--mass M", "--vocabularies K"):
        assert f"[{option}]" in text, option
    assert "N_SUPERPIXELS" not in text and "VOCABULARIES " not in text
