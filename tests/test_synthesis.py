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
