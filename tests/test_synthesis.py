import cv2
import numpy as np

from spacp import SuperpixelSegmenter
from spacp.synthesis import extract_patches, paint


def test_paint_equals_resizing_each_patch_into_its_mask(small_route):
    image = small_route["fall"][4]
    seg = SuperpixelSegmenter(n_segments=60).transform(image)
    rng = np.random.default_rng(0)
    patches = cv2.GaussianBlur(rng.random((seg.n_segments * 16, 16, 3)).astype(np.float32), (5, 5), 1)
    patches = patches.reshape(seg.n_segments, 16, 16, 3)
    out = paint(seg, patches)
    ref = np.zeros_like(out)
    for k in range(seg.n_segments):
        r0, c0, r1, c1 = seg.bbox[k]
        big = cv2.resize(patches[k], (int(c1 - c0), int(r1 - r0)), interpolation=cv2.INTER_LINEAR)
        mask = seg.labels[r0:r1, c0:c1] == k
        ref[r0:r1, c0:c1][mask] = big[mask]
    np.testing.assert_allclose(out, ref, atol=0.02)


def test_extract_then_paint_reproduces_smooth_images(small_route):
    image = cv2.GaussianBlur(small_route["summer"][2], (9, 9), 3).astype(np.float32) / 255
    seg = SuperpixelSegmenter(n_segments=40).transform(image)
    patches, weights = extract_patches(image, seg, 16)
    assert weights.max() == 1 and (weights.reshape(seg.n_segments, -1).sum(1) > 0).all()
    again = paint(seg, patches)
    assert np.abs(again - image).mean() < 0.01


def test_paint_from_a_table_of_word_patches_equals_painting_the_gathered_patches(small_route):
    import pytest

    seg = SuperpixelSegmenter(n_segments=80).transform(small_route["summer"][3])
    rng = np.random.default_rng(0)
    table = rng.random((17, 6, 6, 3), dtype=np.float32)
    words = rng.integers(0, 17, seg.n_segments)
    np.testing.assert_array_equal(paint(seg, table, words), paint(seg, table[words]))
    with pytest.raises(ValueError, match="words must index the 17 patches"):
        paint(seg, table, np.full(seg.n_segments, 17))
    with pytest.raises(ValueError, match=f"words must be {seg.n_segments} integers"):
        paint(seg, table, words[:-1])
    with pytest.raises(ValueError, match=f"words must be {seg.n_segments} integers"):
        paint(seg, table, words.astype(float))


def test_float_predictions_convert_to_the_callers_integer_dtype_as_numpy_rounds():
    """The one-pass conversion of a prediction equals numpy's clip, scale, round, cast."""
    from spacp._pixels import from_float

    rng = np.random.default_rng(1)
    image = (rng.random((31, 47, 3), dtype=np.float32) * 1.4 - 0.2).astype(np.float32)
    image[0, :6, 0] = [0.5 / 255, 1.5 / 255, -0.0, 1.0, 254.5 / 255, 2.0]
    for dtype, top in ((np.uint8, 255.0), (np.uint16, 65535.0)):
        expected = np.floor(np.clip(image, 0.0, 1.0) * top + 0.5).astype(dtype)
        got = from_float(image, np.zeros(image.shape, dtype))
        assert got.dtype == dtype
        np.testing.assert_array_equal(got, expected)
        # a strided view takes numpy's path: the same values
        np.testing.assert_array_equal(from_float(image[:, ::2], np.zeros((31, 24, 3), dtype)),
                                      expected[:, ::2])
