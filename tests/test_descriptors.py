import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError

from spacp import Segmentation, SuperpixelDescriptor, SuperpixelSegmenter
from spacp._usurf import usurf
from spacp.descriptors import surf_scale

from helpers import frozen


# ---------------------------------------------------------------- slow, obviously correct U-SURF
def _box_mean(image, y0, y1, x0, x1):
    """Mean of the piecewise-constant image over [y0, y1] x [x0, x1], border repeated."""
    h, w = image.shape
    total = 0.0
    for r in range(int(np.floor(y0)), int(np.ceil(y1))):
        oy = min(y1, r + 1) - max(y0, r)
        for c in range(int(np.floor(x0)), int(np.ceil(x1))):
            ox = min(x1, c + 1) - max(x0, c)
            if oy > 0 and ox > 0:
                total += oy * ox * image[min(max(r, 0), h - 1), min(max(c, 0), w - 1)]
    return total / ((y1 - y0) * (x1 - x0))


def _slow_usurf(image, cy, cx, s):
    patch = np.zeros((21, 21))
    for i in range(21):
        for j in range(21):
            y0 = cy + (i - 10.5) * s
            x0 = cx + (j - 10.5) * s
            patch[i, j] = _box_mean(image, y0, y0 + s, x0, x0 + s)
    g = [np.exp(-((k - 9.5) ** 2) / (2 * 3.3 ** 2)) for k in range(20)]
    g = np.array(g) / sum(g)
    desc = np.zeros((4, 4, 8))
    noise = 1e-9 * np.abs(patch).max()
    for i in range(20):
        for j in range(20):
            dx = patch[i, j + 1] - patch[i, j] + patch[i + 1, j + 1] - patch[i + 1, j]
            dy = patch[i + 1, j] - patch[i, j] + patch[i + 1, j + 1] - patch[i, j + 1]
            dx = 0.0 if abs(dx) <= noise else dx * g[i] * g[j]
            dy = 0.0 if abs(dy) <= noise else dy * g[i] * g[j]
            cell = desc[i // 5, j // 5]
            if dy >= 0:
                cell[0] += dx
                cell[1] += abs(dx)
            else:
                cell[2] += dx
                cell[3] += abs(dx)
            if dx >= 0:
                cell[4] += dy
                cell[5] += abs(dy)
            else:
                cell[6] += dy
                cell[7] += abs(dy)
    v = desc.ravel()
    return v / (np.sqrt((v ** 2).sum()) + np.finfo(np.float32).eps)


def _slow_descriptors(seg, image255):
    out = []
    for k in range(seg.n_segments):
        cy, cx = seg.centroid[k] + 0.5
        out.append(_slow_usurf(image255, cy, cx, surf_scale(seg)[k]))
    return np.array(out)


def _grey255(image01):
    return image01.astype(np.float32).astype(np.float64) @ np.array([0.299, 0.587, 0.114]) * 255.0


def test_usurf_equals_slow_reference_on_random_image():
    rng = np.random.default_rng(0)
    image = rng.random((50, 70, 3))
    seg = SuperpixelSegmenter(n_segments=40).transform(image)
    fast = SuperpixelDescriptor(color_bins=None, include_y=False, weights=(1, 1, 1)).transform(seg)
    slow = _slow_descriptors(seg, _grey255(image))
    np.testing.assert_allclose(fast, slow, atol=1e-5)


def test_usurf_equals_slow_reference_on_real_frame(nordland_large):
    image = nordland_large["winter"][4][100:220, 300:500]
    seg = SuperpixelSegmenter(n_segments=120).transform(image)
    fast = SuperpixelDescriptor(color_bins=None, include_y=False, weights=(1, 1, 1)).transform(seg)
    slow = _slow_descriptors(seg, _grey255(image / 255.0))
    np.testing.assert_allclose(fast, slow, atol=1e-5)


def test_usurf_at_image_borders_and_scales():
    rng = np.random.default_rng(3)
    image = rng.random((30, 40)) * 255
    cy = np.array([0.3, 29.9, 15.0, 2.0, 15.5])
    cx = np.array([0.2, 39.7, 20.0, 38.0, 20.5])
    s = np.array([0.4, 1.0, 3.7, 0.65, 0.05])
    fast = usurf(image, cy, cx, s)
    for k in range(len(s)):
        np.testing.assert_allclose(fast[k], _slow_usurf(image, cy[k], cx[k], s[k]), atol=1e-5)


def _cells(desc):
    d = np.asarray(desc).reshape(-1, 16, 8)
    dx_energy = np.abs(d[..., [0, 1, 2, 3]]).sum(axis=(1, 2))
    dy_energy = np.abs(d[..., [4, 5, 6, 7]]).sum(axis=(1, 2))
    return dx_energy, dy_energy


def test_step_edges_put_energy_in_their_direction():
    vertical = np.zeros((60, 60))
    vertical[:, 30:] = 200.0
    horizontal = vertical.T.copy()
    c, s = np.array([30.0]), np.array([1.5])
    dx_e, dy_e = _cells(usurf(vertical, c, c, s))
    assert dx_e[0] > 0.99 * (dx_e[0] + dy_e[0])
    dx_e, dy_e = _cells(usurf(horizontal, c, c, s))
    assert dy_e[0] > 0.99 * (dx_e[0] + dy_e[0])
    # a dark-to-bright step to the right gives positive dx sums
    d = usurf(vertical, c, c, s).reshape(16, 8)
    assert d[:, 0].sum() + d[:, 2].sum() > 0


def test_unit_norm_and_brightness_invariance(small_route):
    seg = SuperpixelSegmenter(n_segments=80).transform(small_route["summer"][3])
    desc = SuperpixelDescriptor(color_bins=None, include_y=False, weights=(1, 1, 1))
    a = desc.transform(seg)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-6)
    darker = (small_route["summer"][3] * 0.6).astype(np.float64) / 255.0  # stays in [0, 1]
    brighter = darker + 0.3
    sa = Segmentation.from_labels(darker, seg.labels)
    sb = Segmentation.from_labels(brighter, seg.labels)
    np.testing.assert_allclose(desc.transform(sa), desc.transform(sb), atol=1e-5)


@pytest.mark.parametrize("value", [0.5, 200 / 255, 1.0])
def test_flat_superpixels_give_zero_texture(value):
    seg = SuperpixelSegmenter(n_segments=12).transform(np.full((40, 61, 3), value))
    tex = SuperpixelDescriptor(color_bins=None, include_y=False, weights=(1, 1, 1)).transform(seg)
    assert np.abs(tex).max() == 0.0


def test_default_layout_histograms_and_y(small_route):
    image = small_route["fall"][10]
    seg = SuperpixelSegmenter(n_segments=60).transform(image)
    X = SuperpixelDescriptor(weights=(1, 1, 1)).transform(seg)
    assert X.shape == (seg.n_segments, 159) and X.dtype == np.float32
    hist = X[:, :30].reshape(-1, 3, 10)
    np.testing.assert_allclose(hist.sum(axis=2), 1.0, atol=1e-6)
    # against np.histogram per superpixel with the fixed edges
    from skimage.color import rgb2lab

    lab = rgb2lab(image)
    for k in range(0, seg.n_segments, 9):
        mask = seg.labels == k
        for c, (lo, hi) in enumerate(((0, 100), (-128, 128), (-128, 128))):
            ref, _ = np.histogram(np.clip(lab[..., c][mask], lo, hi - 1e-9), bins=10, range=(lo, hi))
            np.testing.assert_allclose(hist[k, c], ref / mask.sum(), atol=0.05)
    np.testing.assert_allclose(X[:, 158], (seg.centroid[:, 0] + 0.5) / image.shape[0], rtol=1e-6)


def test_blocks_switch_off_weights_and_names(small_route):
    seg = SuperpixelSegmenter(n_segments=50).transform(small_route["winter"][2])
    full = SuperpixelDescriptor(weights=(1, 1, 1)).transform(seg)
    for kw, cols in [
        (dict(color_bins=None), slice(30, 159)),
        (dict(texture=None), np.r_[0:30, 158]),
        (dict(include_y=False), slice(0, 158)),
    ]:
        est = SuperpixelDescriptor(weights=(1, 1, 1), **kw)
        X = est.transform(seg)
        np.testing.assert_allclose(X, full[:, cols], atol=1e-6)
        assert len(est.get_feature_names_out()) == X.shape[1]
    scaled = SuperpixelDescriptor(weights=(2.0, 0.5, 3.0)).transform(seg)
    default = SuperpixelDescriptor().transform(seg)
    np.testing.assert_allclose(default[:, 30:158], 1.5 * full[:, 30:158], atol=1e-6)
    np.testing.assert_allclose(default[:, 158], 4.0 * full[:, 158], atol=1e-6)
    np.testing.assert_allclose(scaled[:, :30], 2 * full[:, :30], atol=1e-6)
    np.testing.assert_allclose(scaled[:, 30:158], 0.5 * full[:, 30:158], atol=1e-6)
    np.testing.assert_allclose(scaled[:, 158], 3 * full[:, 158], atol=1e-6)
    names = SuperpixelDescriptor().get_feature_names_out()
    assert names[0] == "L0" and names[10] == "a0" and names[29] == "b9" and names[-1] == "y"


def test_sift_texture(small_route):
    seg = SuperpixelSegmenter(n_segments=50).transform(small_route["summer"][5])
    X = SuperpixelDescriptor(texture="sift", color_bins=None, include_y=False, weights=(1, 1, 1)).transform(seg)
    assert X.shape == (seg.n_segments, 128)
    norms = np.linalg.norm(X, axis=1)
    assert ((np.abs(norms - 1) < 1e-5) | (norms == 0)).all()
    assert SuperpixelDescriptor(texture="sift").get_feature_names_out()[30] == "sift0"


def test_list_parallel_and_inputs_untouched(small_route):
    frames = [frozen(f) for f in small_route["spring"][:3]]
    segs = SuperpixelSegmenter(n_segments=40).transform(frames)
    a = SuperpixelDescriptor().transform(segs)
    b = SuperpixelDescriptor(n_jobs=2).transform(segs)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    for f, g in zip(frames, small_route["spring"][:3]):
        np.testing.assert_array_equal(f, g)


def test_bad_input_and_parameters():
    seg = SuperpixelSegmenter(n_segments=4).transform(np.zeros((10, 10)))
    with pytest.raises(ValueError, match=r"X\[1\] is a ndarray, not a Segmentation"):
        SuperpixelDescriptor().transform([seg, np.zeros((10, 10))])
    with pytest.raises(ValueError, match="empty"):
        SuperpixelDescriptor().transform([])
    with pytest.raises(ValueError, match="switched off"):
        SuperpixelDescriptor(color_bins=None, texture=None, include_y=False).fit()
    with pytest.raises(ValueError, match="weights"):
        SuperpixelDescriptor(weights=(1, 2)).fit()
    with pytest.raises(InvalidParameterError):
        SuperpixelDescriptor(texture="surf").fit()
    est = SuperpixelDescriptor(color_bins=8)
    assert clone(est).get_params() == est.get_params()
