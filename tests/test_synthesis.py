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


def _bayer_slow(n):
    """The Bayer index matrix by its definition: bit-reversed interleaving of (x ^ y, y)."""
    bits = n.bit_length() - 1
    out = np.zeros((n, n), int)
    for y in range(n):
        for x in range(n):
            v, xy = 0, x ^ y
            for b in range(bits):  # from the least significant bit of each, interleaved
                v = (v << 2) | (((xy >> b) & 1) << 1) | ((y >> b) & 1)
            out[y, x] = v
    return out


def test_dithered_conversion_equals_a_pixel_by_pixel_reference():
    """clip(floor(v * max + 2 (B[y % 8, x % 8] + 1/2) / 64 - 1/2), 0, max) per pixel and
    channel, B the 8 x 8 Bayer matrix (each of 0..63 once), on the one-pass path and
    numpy's alike."""
    from spacp._pixels import BAYER_THRESHOLDS, from_float

    B = _bayer_slow(8)
    assert sorted(B.ravel()) == list(range(64))
    np.testing.assert_array_equal(BAYER_THRESHOLDS,
                                  (2 * (B + 0.5) / 64 - 0.5).astype(np.float32))
    rng = np.random.default_rng(3)
    image = (rng.random((19, 29, 3), dtype=np.float32) * 1.2 - 0.1).astype(np.float32)
    for dtype, top in ((np.uint8, 255), (np.uint16, 65535)):
        expected = np.zeros(image.shape, dtype)
        for y in range(19):
            for x in range(29):
                for c in range(3):
                    v = min(max(float(image[y, x, c]), 0.0), 1.0)
                    t = 2 * (B[y % 8, x % 8] + 0.5) / 64 - 0.5
                    expected[y, x, c] = min(max(int(np.floor(np.float32(v) * np.float32(top)
                                                             + np.float32(t))), 0), top)
        like = np.zeros(image.shape, dtype)
        np.testing.assert_array_equal(from_float(image, like, dither=True), expected)
        # a Fortran-ordered copy takes numpy's path: the same values
        np.testing.assert_array_equal(from_float(np.asfortranarray(image), like, dither=True),
                                      expected)
    grey = from_float(image, np.zeros((19, 29), np.uint8), dither=True)  # grey out: the mean
    assert grey.shape == (19, 29) and grey.dtype == np.uint8
    # floats are never dithered
    np.testing.assert_array_equal(from_float(image, np.zeros(image.shape, np.float32),
                                             dither=True), np.clip(image, 0, 1))


def test_dithering_keeps_a_blocks_mean_and_leaves_no_flat_block_where_values_vary():
    """A smooth region a fraction of a level above an integer: rounding makes it one flat
    level (which OpenSeqSLAM's patch normalisation maps to 0 while a real frame's block maps
    to about 127); dithering keeps its mean to 1/32 of a level and takes at least two levels
    in every block, also where the region is exactly one level (black and white included)."""
    from spacp._pixels import from_float
    from spacp.place_recognition._preprocess import patch_normalise

    like = np.zeros((32, 64, 3), np.uint8)
    for level in (8.2, 100.1, 200.05, 31.25, 3.6, 12.0, 0.0, 255.0):
        image = np.full((32, 64, 3), level / 255, np.float32)
        if level % 1:  # else exactly one level, as a mix of patches that are all one level
            image += np.linspace(0, 0.2 / 255, 64, dtype=np.float32)[None, :, None]  # < 1 level
        image = np.clip(image, 0, 1)
        rounded = from_float(image, like)[..., 0]
        dithered = from_float(image, like, dither=True)[..., 0]
        assert (patch_normalise(rounded) == 0).all()  # every block flat: normalised to 0
        assert 120 < patch_normalise(dithered).mean() < 134
        blocks = dithered.reshape(4, 8, 8, 8).swapaxes(1, 2).reshape(32, 64).astype(float)
        assert (blocks.std(axis=1) > 0).all()
        if 0 < level < 255:  # (at black and white the clipping moves the mean by 1/4)
            want = image[..., 0].reshape(4, 8, 8, 8).swapaxes(1, 2).reshape(32, 64) * 255
            np.testing.assert_allclose(blocks.mean(axis=1), want.mean(axis=1), atol=1 / 32)
