import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from spacp import SuperpixelSegmenter  # noqa: E402
from spacp.plotting import segmentation_boundaries, show_segmentation  # noqa: E402

from helpers import frozen  # noqa: E402


def test_boundaries_drawn_red_and_image_untouched():
    image = frozen(np.full((30, 40, 3), 90, np.uint8))
    labels = np.zeros((30, 40), int)
    labels[:, 20:] = 1
    ax = show_segmentation(image, labels)
    shown = ax.get_images()[0].get_array()
    assert tuple(shown[5, 19]) == (1.0, 0.0, 0.0)  # on the boundary
    np.testing.assert_allclose(shown[5, 5], 90 / 255)  # elsewhere the image
    assert (image == 90).all()
    assert ax.get_title() == "2 superpixels"


def test_segmentation_object_and_size_check():
    image = np.random.default_rng(0).random((30, 40))
    seg = SuperpixelSegmenter(n_segments=8).transform(image)
    ax = show_segmentation(image, seg, title="x")
    assert ax.get_title() == "x"
    with pytest.raises(ValueError, match="the segmentation is 40x30 but the image is 20x30"):
        show_segmentation(image[:, :20], seg)


def test_boundary_mask():
    labels = np.array([[0, 0, 1], [2, 2, 1]])
    assert segmentation_boundaries(labels).astype(int).tolist() == [[1, 1, 0], [0, 1, 0]]
