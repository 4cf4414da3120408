import numpy as np

from spacp.place_recognition._preprocess import patch_normalise, to_grey_uint8


def _slow_patch_normalise(img, s):
    out = img.copy()
    for r in range(0, img.shape[0] - s + 1, s):
        for c in range(0, img.shape[1] - s + 1, s):
            p = img[r:r + s, c:c + s].astype(float)
            sd = p.std(ddof=1)
            for i in range(s):
                for j in range(s):
                    if sd == 0:
                        out[r + i, c + j] = 0  # NaN stored in uint8
                    else:
                        z = (p[i, j] - p.mean()) / sd
                        rz = np.floor(abs(z) + 0.5) * np.sign(z)  # MATLAB round
                        out[r + i, c + j] = min(255, max(0, 127 + rz))
    return out


def test_patch_normalise_matches_loops():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (35, 67), dtype=np.uint8)  # leftover rows and columns
    img[:8, :8] = 17  # a constant patch
    fast = patch_normalise(img, 8)
    np.testing.assert_array_equal(fast, _slow_patch_normalise(img, 8))
    assert (fast[:8, :8] == 0).all()
    np.testing.assert_array_equal(fast[32:], img[32:])  # leftover rows untouched
    stack = np.stack([img, img[::-1]])
    np.testing.assert_array_equal(patch_normalise(stack)[1], _slow_patch_normalise(img[::-1], 8))


def test_grey_is_matlab_rgb2gray():
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]]], np.uint8)
    np.testing.assert_array_equal(to_grey_uint8(rgb), [[76, 150, 29, 18]])
