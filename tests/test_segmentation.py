import numpy as np
import pytest
from scipy import ndimage
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError

from spacp import Segmentation, SuperpixelSegmenter
from spacp.segmentation import BACKENDS, segment

from helpers import frozen


def _connected(seg):
    """Every segment is one 4-connected component (slow, obviously correct)."""
    for k in range(seg.n_segments):
        _, n = ndimage.label(seg.labels == k)
        if n != 1:
            return False
    return True


@pytest.fixture(scope="module")
def route_frame():
    from spacp.datasets import make_route

    return make_route(n_frames=1, image_size=(120, 214), conditions=("fall",), random_state=2)["fall"][0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_labels_connected_and_geometry(route_frame, backend):
    seg = SuperpixelSegmenter(n_segments=150, backend=backend).transform(route_frame)
    assert isinstance(seg, Segmentation)
    labels = seg.labels
    assert labels.shape == route_frame.shape[:2] and labels.dtype == np.int32
    assert set(np.unique(labels)) == set(range(seg.n_segments))
    assert _connected(seg)
    for k in range(0, seg.n_segments, 7):  # geometry against a slow reference
        rows, cols = np.nonzero(labels == k)
        assert seg.area[k] == rows.size
        np.testing.assert_allclose(seg.centroid[k], [rows.mean(), cols.mean()])
        assert seg.bbox[k].tolist() == [rows.min(), cols.min(), rows.max() + 1, cols.max() + 1]
    assert seg.image is not route_frame and np.shares_memory(seg.image, route_frame)


@pytest.mark.parametrize("backend", BACKENDS)
def test_count_within_ten_percent_on_real_frames(nordland_large, backend):
    image = nordland_large["summer"][7]
    for k in (200, 500, 1000, 1500, 2000, 2500):
        n = segment(image, n_segments=k, backend=backend).n_segments
        assert abs(n - k) <= 0.1 * k, (backend, k, n)


def test_count_within_ten_percent_on_full_size_route():
    from spacp.datasets import make_route

    image = make_route(n_frames=1, image_size=(480, 854), conditions=("winter",), random_state=0)["winter"][0]
    for backend in BACKENDS:
        for k in (200, 2500):
            n = segment(image, n_segments=k, backend=backend).n_segments
            assert abs(n - k) <= 0.1 * k, (backend, k, n)


def test_dtypes_and_grey_give_the_same_segmentation(route_frame):
    seg = SuperpixelSegmenter(n_segments=120)
    u8 = seg.transform(route_frame).labels
    u16 = seg.transform(route_frame.astype(np.uint16) * 257).labels
    f = seg.transform(route_frame / 255.0).labels
    np.testing.assert_array_equal(u8, u16)
    np.testing.assert_array_equal(u8, f)
    grey = route_frame.mean(axis=2).astype(np.uint8)
    g2 = seg.transform(grey).labels
    g3 = seg.transform(np.repeat(grey[:, :, None], 3, axis=2)).labels
    g4 = seg.transform(grey[:, :, None]).labels
    np.testing.assert_array_equal(g2, g3)  # compactness means the same for grey input
    np.testing.assert_array_equal(g2, g4)


def test_compactness_controls_regularity(route_frame):
    def boundary_length(seg):
        l = seg.labels
        return (l[1:] != l[:-1]).sum() + (l[:, 1:] != l[:, :-1]).sum()

    loose = segment(route_frame, n_segments=100, compactness=1.0)
    tight = segment(route_frame, n_segments=100, compactness=40.0)
    assert boundary_length(tight) < boundary_length(loose)


def test_segments_follow_edges():
    image = np.zeros((60, 90, 3), np.uint8)
    image[:, 45:] = 255
    for backend in BACKENDS:
        labels = segment(image, n_segments=30, backend=backend).labels
        # no segment straddles the step edge
        assert not (np.isin(labels[:, :45], labels[:, 45:])).any(), backend


def test_list_single_array_and_sequence_inputs(small_route):
    seg = SuperpixelSegmenter(n_segments=60)
    frames = small_route["summer"][:3]
    from_seq = seg.transform(frames)
    from_list = seg.transform([frames[0], frames[1], frames[2]])
    from_stack = seg.transform(np.asarray(frames))
    for a, b, c in zip(from_seq, from_list, from_stack):
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_array_equal(a.labels, c.labels)
    assert isinstance(seg.transform(frames[0]), Segmentation)
    # images of different sizes are fine for the segmenter
    out = seg.transform([frames[0], frames[1][:40, :70]])
    assert out[1].labels.shape == (40, 70)


def test_parallel_equals_serial_and_deterministic(small_route):
    frames = list(small_route["winter"][:4])
    a = SuperpixelSegmenter(n_segments=80).transform(frames)
    b = SuperpixelSegmenter(n_segments=80, n_jobs=2).transform(frames)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.labels, y.labels)
        np.testing.assert_array_equal(x.bbox, y.bbox)


def test_input_not_modified(route_frame):
    image = frozen(route_frame)
    seg = segment(image, n_segments=50)
    np.testing.assert_array_equal(image, route_frame)
    with pytest.raises(ValueError):
        seg.labels[0, 0] = 3  # results are read-only too


@pytest.mark.parametrize(
    "images, match",
    [
        ([], "empty"),
        ([np.zeros((20, 20, 3)), np.full((20, 20, 3), np.nan)], "image 1 has NaN"),
        ([np.zeros((20, 20, 3)), np.full((20, 20, 3), np.inf)], "image 1 has NaN or inf"),
        ([np.zeros((20, 20, 3)), np.full((20, 20, 3), 2.0)], r"image 1 is float with values in \[2, 2\]"),
        ([np.zeros((20, 20, 3)), np.zeros((20, 20, 3, 2))], "image 1 has shape"),
        ([np.zeros((20, 20, 4))], "image 0 has 4 channels"),
        (np.zeros((2, 3, 20, 20, 3)), "shape"),
        ([np.zeros((20, 20), np.int64)], "dtype int64"),
        ("frames/", "must be an image array"),
    ],
)
def test_bad_images(images, match):
    with pytest.raises(ValueError, match=match):
        SuperpixelSegmenter(n_segments=4).transform(images)


def test_too_many_segments_names_the_image():
    with pytest.raises(ValueError, match=r"n_segments=500 is more than the 400 pixels of image 1"):
        SuperpixelSegmenter(n_segments=500).transform([np.zeros((30, 30)), np.zeros((20, 20))])


def test_parameters_validated_and_sklearn_api():
    with pytest.raises(InvalidParameterError):
        SuperpixelSegmenter(n_segments=0).fit()
    with pytest.raises(InvalidParameterError):
        SuperpixelSegmenter(backend="fast-slic").transform(np.zeros((10, 10)))
    with pytest.raises(InvalidParameterError):
        SuperpixelSegmenter(compactness=-1).fit()
    est = SuperpixelSegmenter(n_segments=300, backend="skimage")
    c = clone(est)
    assert c.get_params() == est.get_params()
    assert est.set_params(n_segments=50) is est and est.n_segments == 50
