"""OpenSeqSLAM's image preprocessing: grey conversion, thumbnails, patch normalisation.

In the bottom layer (docs/architecture.md): SeqSLAM, :func:`spacp.datasets.still_frames`
and the predictor's ``still_threshold`` (both through :func:`still_flags`) use the
thumbnails.
"""

import cv2
import numpy as np
from numba import njit

# MATLAB rgb2gray weights (OpenSeqSLAM converts with rgb2gray, then rounds to uint8)
_GREY = np.array([0.298936021293775, 0.587043074451121, 0.114020904255103])


def _matlab_round(x):
    """Round half away from zero, as MATLAB's ``round``."""
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def to_grey_uint8(image):
    """MATLAB ``rgb2gray`` of a uint8 RGB image, rounded to uint8 (grey input passes)."""
    image = np.asarray(image)
    if image.ndim == 2:
        return image.astype(np.uint8, copy=False)
    grey = image[..., :3].astype(np.float64) @ _GREY
    return np.clip(_matlab_round(grey), 0, 255).astype(np.uint8)


def thumbnail(image, size):
    """Grey uint8 thumbnail of ``size = (height, width)`` (area interpolation)."""
    grey = to_grey_uint8(image)
    h, w = size
    if grey.shape != (h, w):
        grey = cv2.resize(grey, (w, h), interpolation=cv2.INTER_AREA)
    return grey


def still_flags(images, threshold, size=(32, 64)):
    """Which of ``images`` (uint8, grey or RGB, in order) are still: their grey
    ``size`` thumbnail differs from the previous image's by less than ``threshold`` grey
    levels at the mean (the first image never is). :func:`spacp.datasets.still_frames`
    checks its arguments and the frames, then calls this for every condition."""
    previous, still = None, []
    for image in images:
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        current = thumbnail(image, tuple(size)).astype(np.int16)
        still.append(previous is not None and np.abs(current - previous).mean() < threshold)
        previous = current
    return np.array(still, bool)


def patch_normalise(images, patch_size=8):
    """OpenSeqSLAM's patch normalisation (mode 1) of grey uint8 images.

    Every non-overlapping ``patch_size`` x ``patch_size`` block, tiled from the top left,
    becomes ``127 + round((p - mean(p)) / std(p, ddof=1))`` stored as uint8 (saturating);
    a constant block (0 / 0) becomes 0, as MATLAB stores NaN in uint8; rows and columns
    left over when the size is not a multiple of ``patch_size`` keep their values.

    Parameters
    ----------
    images : ndarray of uint8, shape (..., H, W)
    patch_size : int, default=8

    Returns
    -------
    ndarray of uint8, same shape

    Examples
    --------
    >>> import numpy as np
    >>> from spacp._preprocess import patch_normalise
    >>> img = np.arange(64, dtype=np.uint8).reshape(8, 8)
    >>> np.unique(patch_normalise(img))
    array([125, 126, 127, 128, 129], dtype=uint8)
    """
    images = np.asarray(images)
    h, w = images.shape[-2:]
    out = images.astype(np.uint8, copy=True)
    if h // patch_size == 0 or w // patch_size == 0 or out.size == 0:
        return out
    _normalise_blocks(out.reshape(-1, h, w), int(patch_size))
    return out


@njit(cache=True, nogil=True)
def _normalise_blocks(stack, s):
    """In place, every block of every image (n, H, W). The block sums are exact (integers,
    then multiples of 1 / s**2), so the result does not depend on the summation order."""
    n, h, w = stack.shape
    m = s * s
    for i in range(n):
        for by in range(0, h - h % s, s):
            for bx in range(0, w - w % s, s):
                total = 0.0
                for y in range(by, by + s):
                    for x in range(bx, bx + s):
                        total += stack[i, y, x]
                mean = total / m
                ss = 0.0
                for y in range(by, by + s):
                    for x in range(bx, bx + s):
                        d = stack[i, y, x] - mean
                        ss += d * d
                std = np.sqrt(ss / (m - 1)) if m > 1 else 0.0
                for y in range(by, by + s):
                    for x in range(bx, bx + s):
                        if std == 0.0:  # 0 / 0 is NaN, which MATLAB stores in uint8 as 0
                            stack[i, y, x] = 0
                        else:
                            z = (stack[i, y, x] - mean) / std
                            r = np.floor(abs(z) + 0.5)
                            v = 127.0 + (r if z >= 0 else -r)
                            stack[i, y, x] = np.uint8(min(255.0, max(0.0, v)))
