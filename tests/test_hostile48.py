"""Hostile round of stop 48: integer and real parameters that took a bool as a number."""

import numpy as np
import pytest
from sklearn.utils._param_validation import Interval, InvalidParameterError

import spacp
import spacp.place_recognition as pr
from spacp._validation import IntInterval, RealInterval
from spacp.datasets import make_route

ESTIMATORS = [spacp.SuperpixelSegmenter, spacp.SuperpixelDescriptor,
              spacp.HierarchicalVocabulary, spacp.TranslationDictionary,
              spacp.AppearanceChangePredictor, pr.SeqSLAM, pr.OnlineSeqSLAM, pr.BriefGist,
              pr.FabMap]


def _numeric(constraints):
    return [c for c in constraints if isinstance(c, Interval)]


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_every_numeric_constraint_refuses_bools(cls):
    """scikit-learn's Interval takes True for 1 (bool is an Integral): every interval of
    spacp's estimators is one of the two that refuse it."""
    for name, constraints in cls._parameter_constraints.items():
        for c in _numeric(constraints):
            assert isinstance(c, (IntInterval, RealInterval)), (cls.__name__, name)
            assert not c.is_satisfied_by(True) and not c.is_satisfied_by(np.bool_(False))


@pytest.mark.parametrize("cls, param", [
    (spacp.SuperpixelSegmenter, "n_segments"), (spacp.SuperpixelSegmenter, "compactness"),
    (spacp.HierarchicalVocabulary, "n_words"), (spacp.HierarchicalVocabulary, "depth"),
    (spacp.SuperpixelSegmenter, "n_jobs")])
def test_a_bool_for_a_number_is_named_at_fit(cls, param):
    route = make_route(n_frames=4, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=0)
    est = cls().set_params(**{param: True})
    X = list(route["summer"])
    if cls is spacp.HierarchicalVocabulary:
        X = spacp.SuperpixelDescriptor().fit_transform(spacp.SuperpixelSegmenter(
            n_segments=40).fit_transform(X))
    with pytest.raises(InvalidParameterError, match=rf"'{param}' parameter .* Got True"):
        est.fit(X)


def test_a_bool_for_seqslam_ds_is_named():
    frames = list(np.random.default_rng(0).integers(0, 256, (20, 32, 64), dtype=np.uint8))
    with pytest.raises(InvalidParameterError, match=r"'ds' parameter .* Got True"):
        pr.SeqSLAM(ds=True).fit(frames)


@pytest.mark.parametrize("traversal", [True, -3])
def test_make_route_refuses_a_bool_or_negative_traversal(traversal):
    """A negative traversal failed deep in numpy's seeding ("expected non-negative
    integer")."""
    with pytest.raises(InvalidParameterError, match="'traversal' parameter"):
        make_route(n_frames=4, image_size=(48, 85), traversal=traversal)
    assert len(make_route(n_frames=2, image_size=(48, 85), traversal=3)["summer"]) == 2


def test_still_frames_refuses_a_sequence_of_two_sizes():
    """A lone sequence's frames of two sizes were compared as resampled thumbnails (an
    aligned dataset's were refused)."""
    from spacp.datasets import still_frames

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (32, 64), dtype=np.uint8) for _ in range(4)]
    frames.append(np.repeat(frames[-1], 2, axis=0))  # the same scene, twice as high
    with pytest.raises(ValueError, match=r"frame 4 is 64x64, frame 0 32x64"):
        still_frames(frames)
    with pytest.raises(ValueError, match=r"condition 'a': frame 4 is 64x64"):
        still_frames({"a": frames, "b": frames})
    assert still_frames(frames[:4] + [frames[3]]).tolist() == [False] * 4 + [True]


def test_an_exif_orientation_is_not_applied(tmp_path):
    """Pixels are read as stored, as scikit-image's imread reads them: a frame whose file
    says "rotate 90 degrees" keeps its stored shape and pixels."""
    Image = pytest.importorskip("PIL.Image")
    from spacp.datasets import load_sequence

    stored = np.zeros((4, 8, 3), np.uint8)
    stored[:, :4] = 255  # left half white
    exif = Image.Exif()
    exif[0x0112] = 6  # orientation: rotate 90 CW to display
    Image.fromarray(stored).save(tmp_path / "0.png", exif=exif)
    assert Image.open(tmp_path / "0.png").getexif().get(0x0112) == 6
    np.testing.assert_array_equal(load_sequence(tmp_path)[0], stored)


@pytest.mark.parametrize("n_words, depth", [(2**20, 2), (2**40, 4)])
def test_a_vocabulary_whose_root_cannot_split_is_refused(n_words, depth):
    """More branches than descriptors left the root a leaf: a vocabulary of one word,
    silently (FabMap(n_words=2**40) matched every image as every other)."""
    X = np.random.default_rng(0).random((500, 128)).astype(np.float32)
    with pytest.raises(ValueError, match=r"splits every node into 1,024, but the tree is "
                                         r"built from 500 descriptors \(n_samples=500\)"):
        spacp.HierarchicalVocabulary(n_words=n_words, depth=depth, random_state=0).fit(X)
    assert spacp.HierarchicalVocabulary(n_words=400, depth=2, random_state=0).fit(X).n_words_ > 1


def test_fabmap_max_keypoints_beyond_a_c_int_is_named():
    frames = list(make_route(n_frames=3, image_size=(120, 214), conditions=("summer",),
                             random_state=0)["summer"])
    with pytest.raises(InvalidParameterError, match="'max_keypoints' parameter"):
        pr.FabMap(n_words=16, max_keypoints=2**31, random_state=0).fit(frames)
    fm = pr.FabMap(n_words=16, max_keypoints=2**31 - 1, random_state=0).fit(frames)
    assert fm.predict(frames).index.tolist() == [0, 1, 2]


@pytest.mark.parametrize("kwargs, match", [
    ({"weights": ("a", "b", "c")}, r"weights must be 3 numbers .* got \('a', 'b', 'c'\)"),
    ({"weights": (1, 2)}, r"weights must be 3 numbers"),  # describe: IndexError before
    ({"weights": (-1, 1, 1)}, r"weights must be 3 numbers"),  # describe took it
    ({"weights": (1e39, 1, 1)}, r"weights must be 3 numbers from 0 to 1e\+06"),  # inf rows
    ({"weights": (True, 1, 1)}, r"weights must be 3 numbers"),
    ({"color_bins": -3}, r"color_bins must be None or an int from 0 to 256, got -3"),
    ({"color_bins": 2.5}, r"color_bins must be None or an int"),
    ({"color_bins": 10**6}, r"color_bins .* got 1000000"),  # 3 million columns a superpixel
    ({"include_y": "no"}, r"include_y must be True or False, got 'no'"),
    ({"texture": np.array(["usurf"])}, r"texture must be 'usurf', 'sift' or None"),
])
def test_describe_checks_its_parameters_as_the_descriptor_does(kwargs, match):
    from spacp.descriptors import describe
    from spacp.segmentation import segment

    seg = segment(np.random.default_rng(1).random((40, 60, 3)), n_segments=12)
    with pytest.raises(ValueError, match=match):
        describe(seg, **kwargs)
    with pytest.raises(ValueError):  # the estimator's own check, or scikit-learn's
        spacp.SuperpixelDescriptor(**kwargs).fit_transform([seg])
    assert describe(seg, weights=np.array([1, 2, 3])).shape == (seg.n_segments, 159)


# ---------------------------------------------------------------- the hunt of stop 48


def _route(n=40, conditions=("summer", "winter")):
    return make_route(n_frames=n, image_size=(48, 85), conditions=conditions, random_state=0)


@pytest.mark.parametrize("vmin, vmax", [(0.1, 0.1), (0.3, 1.2), (1e-3, 1e-3)])
def test_seqslam_never_reports_a_frame_past_the_database(vmin, vmax):
    """Slow trajectories (vmin * ds < ds / 2) could start within ds/2 of the database's end;
    their reported frame, start + ds/2 (OpenSeqSLAM's), lay past it (indices 40-44 of a
    40-frame database), and predict disagreed with decision_function."""
    r = _route()
    db, q = list(r["summer"]), list(r["winter"])
    m = pr.SeqSLAM(vmin=vmin, vmax=vmax).fit(db)
    for queries in (q, db):
        res = m.predict(queries)
        assert res.index.max() < len(db)
        sim = m.decision_function(queries)
        has = res.index >= 0
        assert has.sum() > 20
        # the match is the best start's centre: decision_function's row maximum
        assert (np.nanargmax(sim[has], axis=1) == res.index[has]).all()
    online = pr.OnlineSeqSLAM(vmin=vmin, vmax=vmax).fit(db)
    np.testing.assert_array_equal(online.predict(q).index, m.predict(q).index)


def test_seqslam_at_the_default_velocities_is_unchanged_by_the_cut():
    """At vmin >= 0.5 every start past n_database - ds/2 scores +inf: the cut changes no
    match (the reference: every start searched, as OpenSeqSLAM does)."""
    r = _route()
    db, q = list(r["summer"]), list(r["winter"])
    m = pr.SeqSLAM().fit(db)
    chunks, ds, n_ref, _ = m._search(m._features(q))
    for _, S in chunks:
        assert np.isinf(S[n_ref - ds // 2:]).all()


def test_a_database_too_short_for_a_centred_match_warns():
    frames = [f for f in _route(5)["summer"]]
    m = pr.SeqSLAM(ds=10, vmin=0.1, vmax=0.1, match_window=2).fit(frames)
    with pytest.warns(UserWarning, match="at least 6 database frames"):
        res = m.predict(list(_route(20)["winter"]))
    assert (res.index == -1).all()


@pytest.mark.parametrize("kwargs, match", [
    ({"max_iter": 2**63}, r"'max_iter' parameter of segment must be an int in the range "
                          r"\[1, 1000\]"),  # silently one superpixel before
    ({"max_iter": 2**63 - 1}, "'max_iter'"),  # hung
    ({"compactness": 1e20}, r"'compactness' parameter"),  # one superpixel (float32 overflow)
    ({"n_segments": True}, "'n_segments'"),  # segment() checked nothing
    ({"n_segments": -5}, "'n_segments'"),
])
def test_segment_checks_its_parameters_as_the_segmenter_does(kwargs, match):
    from spacp.segmentation import segment

    image = np.random.default_rng(0).random((48, 85, 3))
    with pytest.raises(ValueError, match=match):
        segment(image, **{"n_segments": 40, **kwargs})
    with pytest.raises(ValueError):
        spacp.SuperpixelSegmenter(**{"n_segments": 40, **kwargs}).fit_transform([image])
    assert segment(image, n_segments=40, compactness=1e6).n_segments > 30  # a grid


def test_seqslam_image_size_is_checked_against_the_pixel_limit():
    frames = list(_route(12, ("summer",))["summer"])
    for cls in (pr.SeqSLAM, pr.OnlineSeqSLAM):
        with pytest.raises(ValueError, match=r"image_size=\(30000, 30000\) is 30000x30000 "
                                             r"pixels .* above the limit"):
            cls(image_size=(30000, 30000)).fit(frames)


def test_an_aligned_ground_truth_places_only_the_frames_a_query_reaches():
    """precision_recall(..., n_database=10**12) made np.arange(10**12) (7.3 TiB)."""
    from spacp.metrics import GroundTruth, precision_recall

    scores, index = np.array([0.9, 0.7, np.nan, 0.4]), np.array([0, 20, -1, 3])
    c = precision_recall(scores, index, tolerance=1, n_database=10**12)
    assert c.max_f_score() == pytest.approx(2 * (2 / 3) * (2 / 4) / (2 / 3 + 2 / 4))
    for nq, nd, t, st in [(20, 35, 5, 8), (30, 10, 2, None), (10, 10, 0, 3), (7, 3, 2.5, 2.5),
                          (10, 10, 1e9, None)]:
        a = GroundTruth.aligned(nq, nd, t, soft_tolerance=st)
        b = GroundTruth.from_places(np.arange(nq), np.arange(nd), t, soft_tolerance=st)
        assert a == b and (a._ignore == b._ignore).all()
    with pytest.raises(ValueError, match="more pairs than a ground truth can index"):
        GroundTruth.aligned(10**10, 10**10)


@pytest.mark.parametrize("precision", [2.0, -1, float("nan"), "0.5", True])
def test_recall_at_precision_names_a_precision_outside_0_1(precision):
    from spacp.metrics import PRCurve, recall_at_precision

    c = PRCurve(np.array([1.0, 1.0, 0.5]), np.array([0.0, 0.3, 0.6]), np.array([np.inf, 2, 1]))
    with pytest.raises(ValueError, match="precision must be a number from 0 to 1"):
        recall_at_precision(c, precision)


@pytest.mark.parametrize("p_e, p_not_e", [(0.0, 0.0), (0.39, 1.0), (0.39, 0.39)])
def test_fabmap_refuses_a_detector_that_cannot_tell_presence(p_e, p_not_e):
    frames = list(make_route(n_frames=3, image_size=(120, 214), conditions=("summer",),
                             random_state=0)["summer"])
    with pytest.raises(ValueError, match=r"p_z_given_not_e=.* must be below p_z_given_e"):
        pr.FabMap(n_words=16, p_z_given_e=p_e, p_z_given_not_e=p_not_e).fit(frames)


def test_fabmap_names_a_database_of_one_frame():
    frames = list(make_route(n_frames=1, image_size=(120, 214), conditions=("summer",),
                             random_state=0)["summer"])
    with pytest.raises(ValueError, match=r"X \(the database, also the training images\) holds "
                                         r"1 image"):
        pr.FabMap(n_words=16).fit(frames)


def test_descriptor_weights_of_zero_on_every_block_are_refused():
    from spacp.descriptors import describe
    from spacp.segmentation import segment

    seg = segment(np.random.default_rng(1).random((40, 60, 3)), n_segments=12)
    with pytest.raises(ValueError, match="every block that is on the weight 0"):
        describe(seg, weights=(0, 0, 0))
    with pytest.raises(ValueError, match="every block that is on the weight 0"):
        describe(seg, weights=(0, 0, 1), include_y=False)
    assert describe(seg, weights=(0, 0, 1)).shape == (seg.n_segments, 159)  # y alone


# ------------------------------------------------- the review of the hunt's fixes


def _noise(n, seed=0):
    return list(np.random.default_rng(seed).integers(0, 256, (n, 32, 64), np.uint8))


@pytest.mark.parametrize("n_db, window", [(4, 0), (5, 2), (3, 0)])
def test_online_never_reports_past_a_database_of_ds_half_or_fewer(n_db, window):
    """A database of ds/2 frames or fewer has no start whose centre is in it: the cut
    S[:n_ref - ds/2] was negative (matches 5-7 of a 4-frame database) or empty (numpy's
    'argmin of an empty sequence')."""
    db, q = _noise(n_db), _noise(20, 1)
    kw = dict(ds=10, vmin=0.1, vmax=0.3, match_window=window)
    with pytest.warns(UserWarning, match="no query can ever have a match"):
        online = pr.OnlineSeqSLAM(**kw).fit(db)
    assert (online.predict(q).index == -1).all()
    with pytest.warns(UserWarning, match="no query"):
        m = pr.SeqSLAM(**kw).fit(db).predict(q)
    assert (m.index == -1).all()
    with pytest.warns(UserWarning, match="no query can ever have a match"):
        again = pr.OnlineSeqSLAM.from_matcher(pr.SeqSLAM(**kw).fit(db))
    assert (again.update_many(q).index == -1).all()


def test_no_second_best_for_any_start_is_no_match():
    """12 frames at the defaults: 4 starts can score and the window excludes 5 either
    side, so every ratio was 0 (-0.0, the most confident score) on noise."""
    db, q = _noise(12), _noise(30, 1)
    for cls in (pr.SeqSLAM, pr.OnlineSeqSLAM):
        with pytest.warns(UserWarning, match=r"only 4 of the database's 12 frames can start "
                                             r"a trajectory .* use match_window < 4"):
            res = cls().fit(db).predict(q)
        assert (res.index == -1).all() and np.isnan(res.score).all()
    # a window that leaves a second best matches again, with ratios below 0
    res = pr.SeqSLAM(match_window=3).fit(db).predict(q)
    assert (res.index >= 0).sum() > 10 and (res.score[res.index >= 0] < 0).all()


@pytest.mark.parametrize("v", [1e19, 1e18, 1001.0])
def test_velocities_past_the_limit_are_refused(v):
    """1e19 overflowed the int64 offsets (reads outside the matrix: scores of 4.5e58);
    1e18 asked numpy for an impossible array."""
    from spacp.place_recognition.seqslam import velocity_offsets

    db = _noise(20)
    for cls in (pr.SeqSLAM, pr.OnlineSeqSLAM):
        with pytest.raises(ValueError, match="'vmin' parameter|'vmax' parameter"):
            cls(vmin=v, vmax=v, match_window=2).fit(db)
    with pytest.raises(ValueError, match="at most 1000 database frames per query frame"):
        velocity_offsets(10, v, v)
    assert velocity_offsets(10, 1000, 1000)[2][0, -1] == 10000


def test_fabmap_checks_its_detector_model_when_it_scores():
    frames = list(make_route(n_frames=4, image_size=(120, 214), conditions=("summer",),
                             random_state=0)["summer"])
    fm = pr.FabMap(n_words=16, random_state=0).fit(frames)
    fm.set_params(p_z_given_e=0.0, p_z_given_not_e=0.0)  # NaN scores before
    with pytest.raises(ValueError, match="must be below p_z_given_e"):
        fm.decision_function(frames[:2])


def test_a_compactness_below_1e_6_is_refused():
    """scikit-image divides by it: 1e-300 overflowed into one superpixel, 5e-324 raised
    ZeroDivisionError."""
    from spacp.segmentation import segment

    image = np.random.default_rng(0).random((48, 85, 3))
    for c in (1e-300, 5e-324):
        with pytest.raises(ValueError, match="'compactness' parameter"):
            segment(image, n_segments=12, backend="skimage", compactness=c)
    assert segment(image, n_segments=12, backend="skimage", compactness=1e-6).n_segments >= 1


def test_ground_truth_queries_refuse_indices_outside_it():
    from spacp.metrics import GroundTruth

    g = GroundTruth.aligned(5, tolerance=1)
    with pytest.raises(IndexError, match=r"cols \(database frames\) must lie in 0..4"):
        g.is_hard([0], [6])  # wrapped onto pair (1, 1): True
    with pytest.raises(IndexError, match=r"rows \(queries\) must lie in 0..4"):
        g.is_ignored([-1], [0])
    with pytest.raises(ValueError, match="rows must be integers"):
        g.is_hard([0.5], [0])  # truncated: True
    for q in (1.5, "1", True):
        with pytest.raises(TypeError, match="query must be an int"):
            g.positives(q)
    for keys in ([2**70], [1.5], [True]):
        with pytest.raises(ValueError, match="hard_keys must be"):
            GroundTruth(2, 10, keys)
    assert g.is_hard(np.array([0, 4]), np.array([1, 2])).tolist() == [True, False]
    assert g.positives(np.int64(1)).tolist() == [0, 1, 2]


def test_an_aligned_ground_truth_of_many_queries_places_only_those_that_reach():
    from spacp.metrics import GroundTruth

    g = GroundTruth.aligned(10**12, 40, tolerance=2)  # 7.3 TiB of places before
    assert g.n_hard == 40 * 5 - 6 + 2 + 1 and g.positives(10**12 - 1).size == 0
    assert g.positives(41).tolist() == [39]


def test_recall_at_precision_takes_a_0_d_array():
    from spacp.metrics import PRCurve, recall_at_precision

    c = PRCurve(np.array([1.0, 1.0, 0.5]), np.array([0.0, 0.3, 0.6]), np.array([np.inf, 2, 1]))
    assert recall_at_precision(c, np.array(0.5)) == recall_at_precision(c, 0.5) == 0.6


def test_weights_below_float32_are_zero_weights():
    from spacp.descriptors import describe
    from spacp.segmentation import segment

    seg = segment(np.random.default_rng(1).random((40, 60, 3)), n_segments=12)
    with pytest.raises(ValueError, match="every block that is on the weight 0"):
        describe(seg, weights=(5e-324, 0, 0), include_y=False)


def test_no_second_best_leaves_the_similarities_alone():
    """The ratio needs a second best; decision_function's similarities do not (they
    were all NaN with the warning)."""
    db, q = _noise(12), _noise(30, 1)
    m = pr.SeqSLAM(ds=10, match_window=10).fit(db)
    sim = m.decision_function(q)
    np.testing.assert_array_equal(sim, m.set_params(match_window=0).decision_function(q))
    assert np.isfinite(sim).sum() == 80
    with pytest.warns(UserWarning, match="no query would have a second best"):
        assert (m.set_params(match_window=10).predict(q).index == -1).all()


def test_online_warns_whenever_its_map_can_match_nothing(tmp_path):
    import pickle

    db = _noise(12)
    o = pr.OnlineSeqSLAM(ds=10, match_window=2).fit(db)
    o.set_params(match_window=10)
    with pytest.warns(UserWarning, match="no query would have a second best"):
        o.reset()
    with pytest.warns(UserWarning, match="no query would have a second best"):
        again = pickle.loads(pickle.dumps(o))
    with pytest.warns(UserWarning, match="no query would have a second best"):
        spacp.load(spacp.save(again, tmp_path / "o.spacp"))


def test_odd_ds_is_named_raised_in_the_no_second_best_warning():
    with pytest.warns(UserWarning, match=r"ds=9 \(raised to 10\)"):
        pr.SeqSLAM(ds=9).fit(_noise(12)).predict(_noise(30, 1))


def test_ground_truth_takes_0_d_indices_and_names_huge_radii():
    from spacp.metrics import GroundTruth

    g = GroundTruth.aligned(5, tolerance=1)
    assert g.positives(np.array(3)).tolist() == [2, 3, 4]
    with pytest.raises(ValueError, match="below 2"):
        g.is_hard(np.array([2**63], np.uint64), np.array([0], np.uint64))
    assert GroundTruth.aligned(10, 10, 10**30).n_hard == 100
    with pytest.raises(ValueError, match="tolerance must be a finite number"):
        GroundTruth.aligned(10, 10, 10**400)


def test_weights_in_float32_subnormals_are_zero_weights():
    from spacp.descriptors import describe
    from spacp.segmentation import segment

    seg = segment(np.random.default_rng(1).random((40, 60, 3)), n_segments=12)
    with pytest.raises(ValueError, match="every block that is on the weight 0"):
        describe(seg, weights=(0, 0, 1e-45))


def test_online_names_a_bad_stream_frame_one_way():
    """check_image called it "image 1", the shape check "frame 1"."""
    db = _noise(30)
    o = pr.OnlineSeqSLAM(ds=4).fit(db)
    o.update(db[0])
    with pytest.raises(ValueError, match=r"^frame 1 has 4 channels"):
        o.update(np.zeros((32, 64, 4)))
    with pytest.raises(ValueError, match=r"^frames\[1\]: frame 2 has 4 channels"):
        o.update_many([db[1], np.zeros((32, 64, 4))])
    with pytest.raises(ValueError, match=r"^frame 1 has shape \(16, 64\)"):
        o.update(np.zeros((16, 64), np.uint8))
