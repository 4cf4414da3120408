import pickle

import cv2
import numpy as np
import pytest

from spacp.datasets import CONDITIONS, AlignedDataset, make_route
from spacp.datasets import route as route_mod
from spacp.place_recognition._preprocess import patch_normalise, thumbnail


def _shift(a, b):
    """Horizontal shift of b against a (phase correlation on grey float images)."""
    ga = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY).astype(np.float64)
    gb = cv2.cvtColor(b, cv2.COLOR_RGB2GRAY).astype(np.float64)
    (dx, dy), _ = cv2.phaseCorrelate(ga, gb)
    return dx, dy


def test_type_shapes_and_ground_truth():
    r = make_route(n_frames=9, image_size=(40, 71), conditions=("summer", "winter"), random_state=3)
    assert isinstance(r, AlignedDataset)
    assert r.conditions == ("summer", "winter")
    assert r.n_frames == 9 and r.image_shape == (40, 71, 3)
    for c in r.conditions:
        seq = r[c]
        assert len(seq) == 9
        assert seq[0].dtype == np.uint8 and seq[0].shape == (40, 71, 3)
        assert np.asarray(seq).shape == (9, 40, 71, 3)
    np.testing.assert_array_equal(r.places, np.arange(9))
    gt = r.ground_truth(tolerance=1)
    assert gt.shape == (9, 9) and gt[4].sum() == 3 and gt[0].sum() == 2


def test_deterministic_and_seed_dependent():
    kw = dict(n_frames=4, image_size=(32, 56), random_state=7)
    a, b = make_route(**kw), make_route(**kw)
    c = make_route(**{**kw, "random_state": 8})
    for cond in CONDITIONS:
        np.testing.assert_array_equal(np.asarray(a[cond]), np.asarray(b[cond]))
        assert np.abs(np.asarray(a[cond]).astype(int) - np.asarray(c[cond])).mean() > 5


def test_lazy_equals_eager_and_pickles():
    kw = dict(n_frames=5, image_size=(36, 64), random_state=2)
    eager, lazy = make_route(**kw), make_route(lazy=True, **kw)
    for cond in CONDITIONS:
        for i in (4, 0, 2):  # any order: every frame renders on its own
            np.testing.assert_array_equal(eager[cond][i], lazy[cond][i])
    clone = pickle.loads(pickle.dumps(lazy["winter"]))
    np.testing.assert_array_equal(clone[3], eager["winter"][3])


def test_frames_are_read_only():
    r = make_route(n_frames=2, image_size=(32, 56), random_state=0)
    with pytest.raises(ValueError):
        r["summer"][0][0, 0, 0] = 1


def test_conditions_differ_by_material_not_by_one_colour_map(small_route):
    summer = np.asarray(small_route["summer"]).astype(np.float64)
    winter = np.asarray(small_route["winter"]).astype(np.float64)
    # winter is brighter and less saturated overall (snow)
    assert winter.mean() > summer.mean() + 10
    sat = lambda x: (x.max(-1) - x.min(-1)).mean()
    assert sat(winter) < 0.6 * sat(summer)
    # no single global colour map explains the change: fit the best per-grey-level mapping
    # summer grey -> winter colour and check that much of the winter image is unexplained
    grey = np.asarray(
        [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in small_route["summer"]]).ravel()
    target = winter.reshape(-1, 3)
    mapped = np.zeros_like(target)
    for level in np.unique(grey):
        sel = grey == level
        mapped[sel] = target[sel].mean(0)
    residual = np.abs(mapped - target).mean()
    assert residual > 10, residual


def test_materials_change_as_seasons():
    """Grass turns to snow, foliage to autumn colours, water to ice, per material."""
    seed, size = 5, (120, 214)
    scene = route_mod._render_scene(40 * 0.12, *size, seed)
    colours = {c: route_mod._colour(scene, c, seed) for c in CONDITIONS}
    mat = scene.material
    grass = mat == route_mod.GRASS
    assert grass.sum() > 100
    g_summer, g_winter = colours["summer"][grass], colours["winter"][grass]
    assert g_summer[:, 1].mean() > g_summer[:, 2].mean() + 0.1  # green
    # much of it under snow: brighter and greyer than the green of summer
    assert g_winter.mean() > g_summer.mean() + 0.1
    assert np.abs(g_winter[:, 1] - g_winter[:, 0]).mean() < \
        0.5 * np.abs(g_summer[:, 1] - g_summer[:, 0]).mean()
    rock = mat == route_mod.ROCK
    if rock.sum() > 20:  # rocks stay mostly rock: much less change than grass
        assert np.abs(colours["winter"][rock] - colours["summer"][rock]).mean() < \
            np.abs(g_winter - g_summer).mean()


def test_consecutive_frames_overlap_with_parallax():
    r = make_route(n_frames=3, image_size=(240, 427), conditions=("summer",), misalignment=0,
                   random_state=1)
    a, b = r["summer"][0], r["summer"][1]
    h = a.shape[0]
    near = _shift(a[int(0.82 * h):int(0.9 * h)], b[int(0.82 * h):int(0.9 * h)])[0]
    far = _shift(a[int(0.2 * h):int(0.45 * h)], b[int(0.2 * h):int(0.45 * h)])[0]
    # the camera moves step * speed * H pixels per frame: the near ground by about 0.12 * 0.64 * 240
    assert abs(near) > 10 and abs(far) < 0.5 * abs(near)
    # consecutive frames overlap: aligned, most of the near band agrees
    assert abs(near) < 0.25 * a.shape[1]


def test_each_condition_misaligned_by_a_pixel_or_two():
    kw = dict(n_frames=6, image_size=(120, 214), conditions=("summer",), random_state=4)
    exact = make_route(misalignment=0, **kw)["summer"]
    shifted = make_route(misalignment=2.0, **kw)["summer"]
    shifts = [np.hypot(*_shift(exact[i], shifted[i])) for i in range(6)]
    assert max(shifts) <= 2 * np.sqrt(2) + 0.3
    assert np.mean(shifts) > 0.3
    # another traversal: same scene, new nuisance
    other = make_route(misalignment=2.0, traversal=1, **kw)["summer"]
    assert not np.array_equal(other[0], shifted[0])
    assert np.abs(other[0].astype(int) - shifted[0]).mean() < 25


def test_route_does_not_repeat():
    r = make_route(n_frames=400, image_size=(32, 64), conditions=("summer",), misalignment=0,
                   random_state=0)
    thumbs = patch_normalise(np.stack([thumbnail(f, (32, 64)) for f in r["summer"]]))
    x = thumbs.reshape(len(thumbs), -1).astype(np.float64)
    from scipy.spatial.distance import cdist

    d = cdist(x, x, "cityblock")
    idx = np.arange(len(x))
    far = np.abs(idx[:, None] - idx[None, :]) > 20
    d_far = np.where(far, d, np.inf).min(1)[:-1]
    d_next = np.diag(d, 1)
    # a frame's next frame is closer than any frame far away along the route
    assert np.mean(d_far <= d_next) < 0.01


def _sad_nn_rate(db, q, tol=2):
    from scipy.spatial.distance import cdist

    prep = lambda s: patch_normalise(np.stack([thumbnail(f, (32, 64)) for f in s])).reshape(
        len(s), -1).astype(np.float64)
    d = cdist(prep(q), prep(db), "cityblock")
    return np.mean(np.abs(d.argmin(1) - np.arange(len(q))) <= tol)


def test_route_is_about_as_hard_as_the_real_frames():
    """Calibrated at the demo's settings (600 frames of 120x214, spring and winter, the
    second half tested): direct SeqSLAM ds=10 on its 64x32 thumbnails lands in 0.5-0.85 and
    a single frame's cross-season nearest neighbour in 0.15-0.35 (the real Nordland 64x32
    frames: 0.83 and 0.22)."""
    from spacp.metrics import aligned_curve
    from spacp.place_recognition import SeqSLAM

    r = make_route(n_frames=600, image_size=(120, 214), conditions=("spring", "winter"),
                   random_state=0, lazy=True)
    spring, winter = list(r["spring"][300:]), list(r["winter"][300:])
    assert 0.5 <= aligned_curve(SeqSLAM(ds=10), winter, spring).max_f_score() <= 0.85
    assert 0.15 <= _sad_nn_rate(winter, spring) <= 0.35


def test_cross_season_matching_is_hard_within_season_easy():
    kw = dict(n_frames=150, image_size=(96, 171), conditions=("summer", "winter"), random_state=1)
    a, b = make_route(**kw), make_route(traversal=1, **kw)
    within = _sad_nn_rate(a["summer"], b["summer"])
    across = _sad_nn_rate(a["summer"], a["winter"])
    assert within > 0.9
    assert across < 0.5
    assert across > 0.02  # hard, not impossible


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_frames=0), "n_frames"),
        (dict(image_size=(4, 4)), "image_size"),
        (dict(image_size="big"), "image_size"),
        (dict(conditions=("summer", "monsoon")), "conditions"),
        (dict(conditions=("summer", "summer")), "conditions"),
        (dict(step=0), "step"),
        (dict(misalignment=-1), "misalignment"),
        (dict(random_state=-3), "random_state"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_route(**{"n_frames": 2, "image_size": (16, 16), **kwargs})
