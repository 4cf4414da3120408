import json

import numpy as np
import pytest

from spacp import AppearanceChangePredictor
from spacp.datasets import make_route
from spacp.experiments import (
    ResultTable,
    brief_gist_variants,
    default_predictor,
    parameter_sweep,
    season_pairs,
    seqslam_sequence_lengths,
)
from spacp.experiments._protocol import split
from spacp.metrics import PRCurve, precision_recall, recall_at_k
from spacp.place_recognition import BriefGist, SeqSLAM


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=40, image_size=(48, 85), conditions=("spring", "fall", "winter"),
                      random_state=1)


def _small(route, n_train=20):
    return default_predictor(route.image_shape, n_train).set_params(vocabulary__n_words=16)


def test_table_checks_columns_and_renders():
    c = PRCurve(np.array([1.0, 0.5]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    t = ResultTable("t", [{"a": 1, "max_f": np.float64(0.25)}, {"a": 2, "max_f": 0.5}], [c, c])
    assert t.columns == ("a", "max_f") and t.column("a") == [1, 2]
    doc = json.loads(t.to_json())
    assert doc["rows"][0] == {"a": 1, "max_f": 0.25} and doc["curves"][1]["recall"] == [0.0, 0.5]
    assert t.to_markdown().splitlines()[2] == "| 1 | 0.250 |"
    with pytest.raises(ValueError, match="differ in their columns"):
        ResultTable("t", [{"a": 1}, {"b": 2}])
    with pytest.raises(ValueError, match="1 curves for 2 rows"):
        ResultTable("t", [{"a": 1}, {"a": 2}], [c])
    with pytest.raises(KeyError, match="no column 'b'"):
        t.column("b")


def test_default_predictor_is_table_ii_at_full_size_and_the_sweep_at_64x32():
    p = default_predictor((480, 854), 900).get_params()
    assert (p["segmenter__n_segments"], p["vocabulary__n_words"], p["dictionary__mass"]) == (
        1000, 10000, 1.0)
    assert default_predictor((1080, 1920), 900).get_params()["segmenter__n_segments"] == 1000
    # the real-frame sweep's choice: 400 superpixels, 0.75 of the mass; words at ~90
    # training descriptors a word: 891 * 400 / 90 = 3960 -> 7 ** 4
    p = default_predictor((32, 64), 891).get_params()
    assert (p["segmenter__n_segments"], p["vocabulary__n_words"], p["dictionary__mass"]) == (
        400, 2401, 0.75)
    # in between, the pixels a superpixel covers grow as a power of the frame's pixels
    per = [h * w / default_predictor((h, w), 300).get_params()["segmenter__n_segments"]
           for h, w in ((32, 64), (60, 107), (120, 214), (240, 427), (400, 700))]
    assert per == sorted(per) and 5 <= per[0] <= 5.3 and per[-1] < 410
    p = default_predictor((120, 214), 300).get_params()
    assert (p["segmenter__n_segments"], p["vocabulary__n_words"]) == (619, 1296)
    assert default_predictor((8, 8), 2).get_params()["vocabulary__n_words"] == 81


@pytest.mark.parametrize("param, small", [("n_vocabularies", 3), ("n_neighbors", 9)])
def test_default_predictor_below_the_papers_frames(param, small):
    # below 854x480 the default averages three vocabulary pairs (one k-means partition is
    # a seed's draw; docs/experiments.md, "The default takes three members") and paints
    # every superpixel from its 9 nearest words ("The soft assignment becomes the small
    # frames' default"); Table II keeps one model and the descent
    assert getattr(default_predictor((480, 854), 900), param) == 1
    assert getattr(default_predictor((1080, 1920), 900), param) == 1
    for shape in ((32, 64), (120, 214), (479, 854), (8, 8)):
        assert getattr(default_predictor(shape, 300), param) == small, shape
    # the caller's choice wins, at either size, and reaches the estimator untouched
    assert getattr(default_predictor((32, 64), 891, **{param: 1}), param) == 1
    assert getattr(default_predictor((480, 854), 900, **{param: 4}), param) == 4
    acp = default_predictor((32, 64), 891, n_jobs=2, **{param: 5})
    assert (getattr(acp, param), acp.n_jobs) == (5, 2)


def test_split_counts_fractions_and_errors():
    assert split(100, 0.25) == (slice(0, 25), slice(25, 100))
    assert split(100, 30, gap=10) == (slice(0, 30), slice(40, 100))
    for bad in (dict(train=0.0), dict(train=99), dict(train=50, gap=49), dict(train="x"),
                dict(train=10, gap=-1)):
        with pytest.raises((ValueError, TypeError)):
            split(100, **bad)


def test_sequence_lengths_equal_a_direct_computation(route):
    """Every row (both ways, both directs, the controls) equals SeqSLAM fed by hand."""
    from spacp.experiments import blur_images

    acp = _small(route)
    table = seqslam_sequence_lengths(route, ds=(4, 6), train=20, predictor=acp)
    assert table.info["source"] == "spring" and table.info["test_frames"] == [20, 40]
    # independent path: fit, predict, render and match by hand
    ref = AppearanceChangePredictor(**acp.get_params(deep=False)).fit(
        route["spring"][:20], route["winter"][:20])
    spring, winter = list(route["spring"][20:]), list(route["winter"][20:])
    stand_ins = {"real": spring, "predicted": ref.predict(spring),
                 "word images": ref.word_images(spring)}
    assert len(table) == 2 * 10
    for row in table:
        images = (blur_images(spring, row["sigma"]) if row["input"] == "blurred"
                  else stand_ins[row["input"]])
        enhance = row["translate"]  # along the predicted sequence, the default
        if row["database"] == "spring":
            db, q = images, winter
        else:
            db, q = winter, images
        s = SeqSLAM(ds=row["ds"], enhance=enhance).fit(db)
        m = s.predict(q)
        c = precision_recall(m.score, m.index, database_places=np.arange(20))
        assert row["max_f"] == pytest.approx(c.max_f_score())
        assert row["recall_at_100"] == pytest.approx(c.recall_at_precision(1.0))
        assert row["average_precision"] == pytest.approx(c.average_precision())
        r = recall_at_k(s.decision_function(q), (1, 5))
        assert (row["recall_at_1"], row["recall_at_5"]) == pytest.approx((r[1], r[5]))
    for d in (4, 6):
        rows = [r for r in table if r["ds"] == d]
        best = max(r["max_f"] for r in rows if r["input"] == "real")
        for way, s in table.info["summary"][d].items():
            mine = {r["input"]: r["max_f"] for r in rows
                    if r["translate"] == way and r["database"] == (
                        "spring" if way == "database" else "winter")}
            assert s["vs_best_direct"] == pytest.approx(mine["predicted"] - best)
            assert s["vs_word_images"] == pytest.approx(mine["predicted"] - mine["word images"])
            assert s["vs_blur"] == pytest.approx(mine["predicted"] - mine["blurred"])


def test_one_way_only_still_reports_both_direct_baselines(route):
    t = seqslam_sequence_lengths(route, ds=(4,), train=20, predictor=_small(route),
                                 translate="queries")
    assert {(r["database"], r["input"]) for r in t if r["input"] == "real"} == {
        ("winter", "real"), ("spring", "real")}
    assert {r["translate"] for r in t} == {"queries"}
    with pytest.raises(ValueError, match="translate must be one of"):
        seqslam_sequence_lengths(route, ds=(4,), train=20, predictor=_small(route),
                                 translate="query")


def test_brief_gist_variants(route):
    t = brief_gist_variants(route, train=20, predictor=_small(route))
    per_way = ["direct", "predicted", "word images", "blurred", "direct", "predicted, WTA",
               "predicted vs word images", "predicted, without y"]
    assert t.column("variant") == per_way * 2
    assert t.column("translate") == ["database"] * 8 + ["queries"] * 8
    direct = precision_recall(BriefGist().fit(list(route["winter"][20:])).decision_function(
        list(route["spring"][20:])))
    row = next(r for r in t if r["translate"] == "queries" and r["variant"] == "direct"
               and r["database"] == "winter")
    assert row["max_f"] == pytest.approx(direct.max_f_score())
    assert all(0 <= r["max_f"] <= 1 for r in t)


def _cached_feature_calls(cache):
    return len([p for p in cache.rglob("output.pkl") if "_described" in str(p)])


def test_sweep_segments_each_image_once_per_superpixel_count_and_resumes(route, tmp_path,
                                                                          monkeypatch):
    grid = {"segmenter__n_segments": [40, 60], "vocabulary__n_words": [16, 81],
            "dictionary__mass": ["wta", 0.5, 1.0]}
    kw = dict(train=20, predictor=_small(route), matcher=SeqSLAM(ds=4), param_grid=grid,
              memory=tmp_path)
    t = parameter_sweep(route, **kw)
    assert len(t) == 24 and set(t.column("translate")) == {"database", "queries"}
    assert sorted({(r["n_segments"], r["n_words"]) for r in t}) == [(40, 16), (40, 81),
                                                                     (60, 16), (60, 81)]
    # 2 superpixel counts x (20 + 20 training images + 20 queries): segmented once each
    assert _cached_feature_calls(tmp_path) == 2 * 60
    # a second run (an interrupted sweep started again) fits nothing: every fit is cached
    def no_fit(*a, **k):
        raise AssertionError("refitted a cached setting")

    monkeypatch.setattr(AppearanceChangePredictor, "fit", no_fit)
    again = parameter_sweep(route, **kw)
    assert again.rows == t.rows


def test_season_pairs_default_pairs(route):
    t = season_pairs(route, train=20, predictor=_small(route), matcher=SeqSLAM(ds=4))
    pairs = [(r["source"], r["target"]) for r in t][::10]
    assert pairs == [("spring", "winter"), ("fall", "winter"), ("winter", "spring"),
                     ("winter", "fall")]


def test_bad_conditions_are_named(route):
    with pytest.raises(ValueError, match="'autumn' is not in the dataset"):
        seqslam_sequence_lengths(route, source="autumn", train=20)
    with pytest.raises(ValueError, match="both 'winter'"):
        seqslam_sequence_lengths(route, source="winter", train=20)
    with pytest.raises(TypeError, match="AlignedDataset"):
        seqslam_sequence_lengths([1, 2, 3])


def test_experiments_on_shared_nordland(nordland_small):
    """Every experiment runs on the real 64x32 frames (a short stretch here)."""
    d = nordland_small.subset(slice(0, 120))
    # one member of 150 superpixels: what is tested is that each study runs on real frames,
    # not the default's numbers (three members of 400 took three times as long)
    acp = default_predictor(d.image_shape, 60).set_params(
        vocabulary__n_words=16, n_vocabularies=1, segmenter__n_segments=150)
    kw = dict(train=60, predictor=acp)
    assert seqslam_sequence_lengths(d, ds=(4,), **kw).info["source"] == "summer"
    assert len(brief_gist_variants(d, **kw)) == 16
    assert len(parameter_sweep(d, matcher=SeqSLAM(ds=4),
                               param_grid={"dictionary__mass": ["wta", 1.0]}, **kw)) == 4
    assert len(season_pairs(d, matcher=SeqSLAM(ds=4), **kw)) == 20


def test_sweep_runs_a_setting_shared_by_sub_grids_once(route):
    grid = [{"vocabulary__n_words": [16, 81]}, {"dictionary__mass": ["wta", 1.0]}]
    t = parameter_sweep(route, train=20, predictor=_small(route), matcher=SeqSLAM(ds=4),
                        param_grid=grid)
    assert [(r["n_words"], r["mass"]) for r in t][::2] == [(16, 0.75), (16, "wta"), (16, 1.0),
                                                          (81, 0.75)]


def test_a_sweep_over_auto_words_shows_the_setting_and_the_words_made(route):
    grid = {"vocabulary__n_words": ["auto", 16],
            "vocabulary__descriptors_per_word": [60.0]}
    t = parameter_sweep(route, train=20, predictor=_small(route), matcher=SeqSLAM(ds=4),
                        param_grid=grid, translate="database")
    rows = {r["n_words"]: r for r in t}
    assert set(rows) == {"auto", 16} and rows[16]["n_words_"] == 16
    # 20 training frames of about 245 superpixels at 60 a word: 3 ** 4 words
    assert rows["auto"]["n_words_"] == 81
    assert "auto" in t.to_markdown() and '"n_words": "auto"' in t.to_json()
