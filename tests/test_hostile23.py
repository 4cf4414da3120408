"""Hostile-user round on issue 23's dithering (``AppearanceChangePredictor(dither=...)``):
the parameter set after fit, saved, pickled before it existed, shown by ``spacp info``,
chosen from the command line; the conversion's two code paths at the thresholds' edges and
at black and white. The tests marked "failed before" did so on main before their fix."""

import pickle

import numpy as np
import pytest

import spacp
from spacp import AppearanceChangePredictor
from spacp.cli import main
from spacp.datasets import make_route

COMMITTED = __import__("pathlib").Path(__file__).parent / "data" / "model-format-1.spacp"


@pytest.fixture(scope="module")
def pairs():
    route = make_route(n_frames=6, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=0)
    return list(route["summer"]), list(route["winter"])


@pytest.fixture(scope="module")
def fitted(pairs):
    X, y = pairs
    return AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=60, vocabulary__n_words=16).fit(X, y)


def _fresh(fitted):
    return pickle.loads(pickle.dumps(fitted))


# --- the parameter set after fit -------------------------------------------------------------

@pytest.mark.parametrize("bad", [None, "no", "yes", 2, 0, np.array([True, False])])
def test_a_bad_dither_set_after_fit_is_refused_by_predict_naming_it(fitted, pairs, bad):
    # failed before: predict read bool(self.dither) unchecked, so "no" dithered, None
    # rounded (both silently), and an array raised numpy's "truth value is ambiguous"
    acp = _fresh(fitted).set_params(dither=bad)
    for call in (acp.predict, acp.transform, acp.word_images,
                 lambda X: acp.word_images(X, condition="target")):
        with pytest.raises(ValueError, match="'dither' parameter of AppearanceChangePredictor"):
            call(pairs[0][0])


def test_numpy_bools_are_the_bools_they_hold(fitted, pairs):
    acp = _fresh(fitted)
    image = pairs[0][0]
    dithered, rounded = acp.predict(image), acp.set_params(dither=False).predict(image)
    assert (dithered != rounded).any()
    np.testing.assert_array_equal(acp.set_params(dither=np.False_).predict(image), rounded)
    np.testing.assert_array_equal(acp.set_params(dither=np.True_).predict(image), dithered)


def test_save_refuses_a_dither_that_load_would_refuse(fitted, tmp_path):
    # failed before: save wrote the file, and only load refused it ("is not a valid ...")
    path = tmp_path / "m.spacp"
    with pytest.raises(ValueError, match=r"model \(AppearanceChangePredictor\): The 'dither' "
                                         r"parameter .* Got 'no' instead\. Nothing was written"):
        spacp.save(_fresh(fitted).set_params(dither="no"), path)
    assert not path.exists()
    spacp.save(fitted, path)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="'dither' parameter"):
        spacp.save(_fresh(fitted).set_params(dither=None), path)
    assert path.read_bytes() == before  # the file already there is left as it was
    for value in (True, False, np.True_, np.False_):
        spacp.save(_fresh(fitted).set_params(dither=value), path)
        assert spacp.load(path).dither is bool(value)


# --- a pickle written before dither existed --------------------------------------------------

def _pickle_without_dither(model, path, monkeypatch):
    """A legacy model file as spacp 0.2.0 wrote it before ``dither``: the predictor's
    pickled state has no ``dither``."""
    import joblib

    from spacp.persistence import _FORMAT

    def old_getstate(self):
        state = self.__dict__.copy()
        state.pop("_patch_cache", None)
        state.pop("dither")
        return state

    with monkeypatch.context() as m:
        m.setattr(AppearanceChangePredictor, "__getstate__", old_getstate)
        joblib.dump({"format": _FORMAT, "spacp_version": spacp.__version__, "model": model},
                    path)


def test_a_pickle_from_before_dither_loads_rounding_and_converts(fitted, pairs, tmp_path,
                                                                 monkeypatch):
    # failed before: AttributeError 'AppearanceChangePredictor' object has no attribute
    # 'dither' (in predict, repr, get_params and spacp convert)
    old = tmp_path / "old.pkl"
    _pickle_without_dither(fitted, old, monkeypatch)
    model = spacp.load(old, trust_pickle=True)
    assert model.dither is False and "dither=False" in repr(model)
    image = pairs[0][0]
    np.testing.assert_array_equal(model.predict(image),
                                  _fresh(fitted).set_params(dither=False).predict(image))
    from spacp.persistence import convert

    new = convert(old, tmp_path / "new.spacp", trust_pickle=True)
    assert spacp.load(new).dither is False  # recorded explicitly from now on


# --- the command line ------------------------------------------------------------------------

def test_info_says_what_a_file_without_dither_predicts_with(fitted, tmp_path, capsys):
    # failed before: info listed the file's parameters only, with no word of dither,
    # though the file loads (and predicts) with dither=False
    assert main(["info", str(COMMITTED)]) == 0
    out = capsys.readouterr().out
    assert "not in the file (it predates them), loaded as: dither=False" in out
    assert spacp.load(COMMITTED).dither is False
    path = spacp.save(fitted, tmp_path / "m.spacp")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "dither=True" in out and "not in the file" not in out


@pytest.fixture(scope="module")
def route_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("route")
    assert main(["route", "--out", str(root), "--n-frames", "10", "--size", "85x48",
                 "--conditions", "spring", "winter", "--quiet"]) == 0
    return root


def test_fit_no_dither_records_rounding_and_predict_keeps_the_settings_apart(
        route_dir, tmp_path, capsys):
    # failed before: fit had no way to choose (--no-dither was an unknown argument)
    from spacp.datasets import load_sequence

    common = ["fit", "--source", str(route_dir / "spring"), "--target",
              str(route_dir / "winter"), "--n-superpixels", "40", "--n-words", "8", "--quiet"]
    rounded_model, dithered_model = tmp_path / "r.spacp", tmp_path / "d.spacp"
    assert main(common + ["-o", str(rounded_model), "--no-dither"]) == 0
    assert main(common + ["-o", str(dithered_model)]) == 0
    r, d = spacp.load(rounded_model), spacp.load(dithered_model)
    assert r.dither is False and d.dither is True
    frames = list(load_sequence(route_dir / "spring"))
    out = tmp_path / "pred"
    assert main(["predict", str(dithered_model), str(route_dir / "spring"), str(out),
                 "--quiet"]) == 0
    np.testing.assert_array_equal(np.asarray(load_sequence(out)), np.stack(d.predict(frames)))
    capsys.readouterr()
    # the folder holds the other setting's predictions: refused, not kept as if resumed
    assert main(["predict", str(rounded_model), str(route_dir / "spring"), str(out),
                 "--quiet"]) == 2
    assert "made by another model" in capsys.readouterr().err
    assert main(["predict", str(rounded_model), str(route_dir / "spring"), str(out),
                 "--quiet", "--overwrite"]) == 0
    rounded = np.asarray(load_sequence(out))
    np.testing.assert_array_equal(rounded, np.stack(r.predict(frames)))
    np.testing.assert_array_equal(rounded, np.stack(d.set_params(dither=False).predict(frames)))
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "--no-dither" in capsys.readouterr().out


# --- the conversion itself -------------------------------------------------------------------

@pytest.mark.parametrize("dtype, top", [(np.uint8, 255), (np.uint16, 65535)])
def test_both_paths_agree_where_v_max_plus_t_is_a_whole_number(dtype, top):
    """Values placed so that ``v * max + t`` lands on an integer (and one float32 step
    either side): numba's one pass and numpy's path (a Fortran-ordered copy) agree, and
    with a slow reference per pixel."""
    from spacp._pixels import dither_thresholds, from_float

    h, w = 16, 24
    t = dither_thresholds(h, w)[:, :, None]
    k = np.random.default_rng(1).integers(-1, top + 2, (h, w, 3)).astype(np.float32)
    exact = ((k - t) / np.float32(top)).astype(np.float32)
    like = np.zeros(exact.shape, dtype)
    for v in (exact, np.nextafter(exact, np.float32(2)), np.nextafter(exact, np.float32(-2))):
        v = np.ascontiguousarray(v, np.float32)
        fast = from_float(v, like, dither=True)
        np.testing.assert_array_equal(fast, from_float(np.asfortranarray(v), like, dither=True))
        c = np.clip(v, 0, 1)
        slow = np.array([min(max(int(np.floor(np.float32(a) * np.float32(top) + np.float32(b))),
                                 0), top) for a, b in zip(c.ravel(), np.broadcast_to(t, c.shape).ravel())])
        np.testing.assert_array_equal(fast.ravel(), slow)


@pytest.mark.parametrize("dtype, top", [(np.uint8, 255), (np.uint16, 65535)])
def test_black_and_white_stay_in_range_and_take_the_documented_two_levels(dtype, top):
    """Exact black and white (and beyond them) clip into [0, max]; as documented, a
    region of exact black comes out 0 and 1 (a quarter of its pixels 1), exact white
    max and max - 1 (a quarter max - 1), on both paths, grey and RGB, any size."""
    from spacp._pixels import from_float

    for shape in ((1, 1), (7, 9), (9, 7), (16, 16), (5, 40)):
        for value, levels in ((0.0, (0, 1)), (-0.5, (0, 1)), (1.0, (top - 1, top)),
                              (1.5, (top - 1, top))):
            image = np.full(shape + (3,), value, np.float32)
            for like in (np.zeros(shape + (3,), dtype), np.zeros(shape, dtype)):
                for src in (image, np.asfortranarray(image)):
                    out = from_float(src, like, dither=True)
                    assert out.dtype == dtype and out.shape == like.shape
                    assert set(np.unique(out)) <= set(levels)
                    if shape == (16, 16):
                        high = (out == levels[1]).mean()
                        assert high == (0.25 if levels[0] == 0 else 0.75)
            # rounding keeps them exact
            rounded = from_float(image, np.zeros(shape + (3,), dtype))
            assert (rounded == (0 if value <= 0 else top)).all()


def test_reports_say_whether_the_predictions_were_dithered(route_dir, tmp_path):
    # failed before: neither an experiment's info (the demo report's parameters) nor
    # evaluate's JSON said it, though rounded and dithered predictions score apart
    import json

    from spacp.datasets import load_aligned
    from spacp.experiments import ExperimentRun, default_predictor

    data = load_aligned({"spring": route_dir / "spring", "winter": route_dir / "winter"})
    for value in (True, False):
        acp = default_predictor(data.image_shape, 5).set_params(dither=value)
        run = ExperimentRun(data, "spring", "winter", 5, 0, acp)
        assert run.info()["predictor"]["dither"] is value
    model = spacp.save(AppearanceChangePredictor(random_state=0, dither=False).set_params(
        segmenter__n_segments=40, vocabulary__n_words=8).fit(
        list(data["spring"]), list(data["winter"])), tmp_path / "m.spacp")
    out = tmp_path / "result.json"
    assert main(["evaluate", "--database", str(route_dir / "winter"), "--queries",
                 str(route_dir / "spring"), "--model", str(model), "--matcher", "brief-gist",
                 "--predictions", str(tmp_path / "pred"), "--out", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["dither"] is False


def test_converting_the_format_1_file_records_its_rounding_and_predicts_as_recorded(tmp_path):
    """The committed spacp 0.1 file, rewritten today: the new file says dither=False
    (so it keeps predicting what it did, whatever later defaults are), and predicts the
    recorded outputs; the clone of a loaded old model (inverse, GridSearchCV's) keeps it."""
    from spacp.persistence import convert, read_manifest

    new = convert(COMMITTED, tmp_path / "new.spacp")
    assert read_manifest(new)["model"]["params"]["dither"] is False
    recorded = np.load(COMMITTED.with_name("model-format-1-io.npz"), allow_pickle=False)
    model = spacp.load(new)
    np.testing.assert_array_equal(np.stack(model.predict(list(recorded["inputs"]))),
                                  recorded["predictions"])
    assert model.inverse().dither is False


def test_a_sweep_over_dither_says_which_rows_are_dithered():
    # failed before: the rows kept n_segments, n_words and mass only, so a grid over
    # dither gave pairs of rows that differ in their scores and in nothing else
    from spacp.experiments import default_predictor, parameter_sweep
    from spacp.place_recognition import SeqSLAM

    route = make_route(n_frames=24, image_size=(48, 85), conditions=("spring", "winter"),
                       random_state=0)
    acp = default_predictor(route.image_shape, 12).set_params(vocabulary__n_words=16,
                                                              segmenter__n_segments=60)
    table = parameter_sweep(route, train=12, predictor=acp, matcher=SeqSLAM(ds=4),
                            param_grid={"dither": [True, False],
                                        "dictionary__mass": ["wta", 1.0]})
    assert table.columns[:4] == ("n_segments", "n_words", "mass", "dither")
    settings = [(r["dither"], r["mass"], r["translate"]) for r in table.rows]
    assert len(set(settings)) == len(settings) == 8
    assert "| dither |" in table.to_markdown()
    # no new column where the grid sets nothing else (the default sweep's columns)
    plain = parameter_sweep(route, train=12, predictor=acp, matcher=SeqSLAM(ds=4),
                            param_grid={"vocabulary__n_words": [16]})
    assert plain.columns[:4] == ("n_segments", "n_words", "mass", "translate")
