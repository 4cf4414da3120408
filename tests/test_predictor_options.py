"""The default predictor with a few parameters changed: ``predictor={...}`` in the
experiments and the demo, and ``--n-superpixels / --n-words / --mass / --vocabularies`` on
``spacp demo`` and ``spacp experiment`` (as on ``spacp fit``)."""

import json

import pytest

from spacp import experiments
from spacp.cli import build_parser, main
from spacp.datasets import make_route
from spacp.demo import run_demo
from spacp.experiments import ExperimentRun, default_predictor


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=30, image_size=(48, 85), conditions=("spring", "winter"),
                      random_state=0)


def test_a_dict_sets_parameters_on_the_default_predictor(route):
    params = {"n_vocabularies": 1, "segmenter__n_segments": 40, "dictionary__mass": "wta"}
    asked = dict(params)
    run = ExperimentRun(route, None, "winter", 15, 0, params, random_state=3)
    got = run.predictor.get_params()
    expected = default_predictor(route.image_shape, 15, random_state=3).set_params(
        **params).get_params()
    for key in ("n_vocabularies", "segmenter__n_segments", "dictionary__mass",
                "vocabulary__n_words", "random_state"):
        assert got[key] == expected[key], key
    assert got["n_vocabularies"] == 1 and got["segmenter__n_segments"] == 40
    assert params == asked  # the caller's dict is not modified
    # an empty dict (the CLI without options) is the default predictor itself
    empty = ExperimentRun(route, None, "winter", 15, 0, {}, random_state=3).predictor
    assert empty.get_params()["n_vocabularies"] == default_predictor(
        route.image_shape, 15).n_vocabularies == 3


def test_a_dict_with_an_unknown_parameter_is_refused_by_name(route):
    with pytest.raises(ValueError, match=r"n_vocabulary is not a parameter"):
        ExperimentRun(route, None, "winter", 15, 0, {"n_vocabulary": 1})
    with pytest.raises(ValueError, match=r"segmenter__n_segment, words are not parameters"):
        ExperimentRun(route, None, "winter", 15, 0, {"words": 4, "segmenter__n_segment": 4})
    with pytest.raises(TypeError, match="AppearanceChangePredictor or a dict"):
        ExperimentRun(route, None, "winter", 15, 0, [("n_vocabularies", 1)])


def test_the_demo_trains_the_predictor_it_is_given(tmp_path):
    res = run_demo(out=tmp_path, n_frames=40, image_size=(48, 85), quiet=True,
                   predictor={"n_vocabularies": 1, "vocabulary__n_words": 16})
    p = json.loads((tmp_path / "results.json").read_text())["parameters"]["predictor"]
    assert p["n_vocabularies"] == 1 and p["vocabulary__n_words"] == 16
    assert res["parameters"]["predictor"] == p


@pytest.mark.parametrize("command", [["demo"], ["experiment", "season-pairs", "--data", "x",
                                                "--out", "y"]])
def test_demo_and_experiment_take_the_fit_commands_predictor_options(command):
    parser = build_parser()
    args = parser.parse_args(command + ["--n-superpixels", "50", "--n-words", "81", "--mass",
                                        "wta", "--vocabularies", "1"])
    from spacp.cli import _predictor_params

    assert _predictor_params(args) == {"segmenter__n_segments": 50, "vocabulary__n_words": 81,
                                       "dictionary__mass": "wta", "n_vocabularies": 1}
    assert _predictor_params(parser.parse_args(command)) == {}
    with pytest.raises(SystemExit):
        parser.parse_args(command + ["--vocabularies", "0"])


def test_experiment_command_passes_the_options_to_the_experiment(monkeypatch, tmp_path, route):
    seen = {}

    def fake(dataset, **kwargs):  # records what the command asked for, then fails cleanly
        seen.update(kwargs)
        raise RuntimeError("stop here")

    from spacp import cli

    monkeypatch.setattr(experiments, "season_pairs", fake)
    monkeypatch.setattr(cli, "_demo_data", lambda args: route)  # "nordland" without a fetch
    with pytest.raises(RuntimeError, match="stop here"):
        main(["experiment", "season-pairs", "--data", "nordland", "--out", str(tmp_path / "o"),
              "--vocabularies", "1", "--mass", "0.5", "--quiet"])
    assert seen["predictor"] == {"n_vocabularies": 1, "dictionary__mass": 0.5}


def test_info_says_which_mass_the_predictions_use(tmp_path, capsys, route):
    from spacp import AppearanceChangePredictor
    from spacp.persistence import save

    S, W = list(route["spring"][:6]), list(route["winter"][:6])
    acp = AppearanceChangePredictor(random_state=0, n_vocabularies=2).set_params(
        segmenter__n_segments=20, vocabulary__n_words=4, dictionary__mass=1.0).fit(S, W)
    acp.set_params(dictionary__mass="wta")  # after fit: what predictions now use
    save(acp, tmp_path / "m.spacp")
    assert main(["info", str(tmp_path / "m.spacp")]) == 0
    out = capsys.readouterr().out
    assert "predictions: mass='wta' (dictionary's), dither=True, 2 members averaged" in out
    assert "mass=1.0" in out  # the fitted dictionary_ still shows the mass it was made with
    save(acp.set_params(n_vocabularies=1, dictionary__mass=0.5).fit(S, W), tmp_path / "one.spacp")
    main(["info", str(tmp_path / "one.spacp")])
    assert ("predictions: mass=0.5 (dictionary's), dither=True, 1 member, "
            "painting='translation'\n") in capsys.readouterr().out
