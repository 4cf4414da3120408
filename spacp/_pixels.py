"""The one place where an image changes dtype or colour space (package-internal).

Images enter spacp as uint8, uint16 or float in [0, 1], grey or RGB, and are checked by
:mod:`spacp._validation`. Inside, the superpixel pipeline works on float32 RGB in [0, 1] and
on CIE Lab (float32, L in [0, 100]); the place recognisers work on uint8. Every conversion
between these lives here, so that each is done one way only:

- :func:`to_float_rgb`, :func:`from_float`: float32 RGB in [0, 1] and back to the caller's
  dtype and channel count (round half up for integers, or ordered dithering with
  ``dither=True``: :data:`BAYER_THRESHOLDS`);
- :func:`to_uint8`, :func:`to_rgb_uint8`: 8 bits (uint16 by ``(v + 128) // 257``, floats by
  ``floor(255 v + 1/2)`` in their own precision);
- :func:`to_lab`, :func:`grey255`: the colour spaces of segmentation and description;
- :class:`Pixels` and :func:`prepare`: one checked image with its float RGB and Lab,
  converted once and handed from stage to stage inside a pipeline.
"""

from dataclasses import dataclass

import cv2
import numpy as np

_INTEGER_MAX = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}
# grey in 8-bit units as one linear map of float RGB (ITU-R BT.601 luma)
_GREY_WEIGHTS = np.array([0.299, 0.587, 0.114]) * 255.0


def _bayer(n):
    """The ``n x n`` Bayer index matrix (n a power of 2): 0 .. n*n - 1, each once."""
    b = np.zeros((1, 1), np.int64)
    while b.shape[0] < n:
        b = np.block([[4 * b, 4 * b + 2], [4 * b + 3, 4 * b + 1]])
    return b


# ordered dithering's thresholds: floor(v + t) with t = 2 (index + 1/2) / 64 - 1/2 of an 8 x 8
# Bayer matrix tiled from the top left (pixel (y, x) takes t[y % 8, x % 8]), so t spans two
# levels, (-1/2, 3/2), as TPDF dither in audio spans two least significant bits: a block
# keeps its mean (to 1/32 of a level) and takes at least two levels whatever its values,
# even where the float prediction is one exact level (a mix of patches that are all one
# level, the black of a tunnel); one level's span left those flat (docs/experiments.md:
# flat blocks and SeqSLAM's patch normalisation)
BAYER_THRESHOLDS = (2 * (_bayer(8) + 0.5) / 64 - 0.5).astype(np.float32)


def dither_thresholds(height, width):
    """The thresholds of ordered dithering for an image of ``height x width`` (float32)."""
    reps = (-(-height // 8), -(-width // 8))
    return np.tile(BAYER_THRESHOLDS, reps)[:height, :width]


def to_float_rgb(image):
    """float32 RGB in [0, 1] of a checked image (a new array; the input is untouched)."""
    if image.dtype in _INTEGER_MAX:
        out = image.astype(np.float32) * np.float32(1.0 / _INTEGER_MAX[image.dtype])
    else:
        out = image.astype(np.float32, copy=True)
    if out.ndim == 2:
        out = np.repeat(out[:, :, None], 3, axis=2)
    elif out.shape[2] == 1:
        out = np.repeat(out, 3, axis=2)
    return out


def from_float(image, like, dither=False):
    """A float image in [0, 1] in the dtype (and channel count) of the checked ``like``.

    Integer dtypes take ``floor(v * max + 1/2)`` or, with ``dither``, ordered dithering
    ``clip(floor(v * max + t), 0, max)`` with the thresholds ``t`` of
    :data:`BAYER_THRESHOLDS`, two levels wide (the same mean, and no 8 x 8 block of one
    level; within half a level of 0 and max the clipping moves the mean, by 1/4 of a level
    at exactly 0 or max). Float dtypes are never dithered."""
    if (like.dtype in _INTEGER_MAX and image.dtype == np.float32 and image.ndim == 3
            and like.shape == image.shape and image.flags.c_contiguous):
        # light: numba's kernel is loaded for a prediction's usual way out (one pass) only
        from ._paint import unit_to_integer

        out = np.empty(like.shape, like.dtype)
        unit_to_integer(image, _INTEGER_MAX[like.dtype], out, BAYER_THRESHOLDS, bool(dither))
        return out
    image = np.clip(image, 0.0, 1.0)
    if like.ndim == 2:
        image = image.mean(axis=2) if image.ndim == 3 else image
    elif like.shape[2] == 1 and image.ndim == 3:
        image = image.mean(axis=2, keepdims=True)
    if like.dtype in _INTEGER_MAX:
        scale = _INTEGER_MAX[like.dtype]
        if not dither:
            return np.floor(image * scale + 0.5).astype(like.dtype)
        t = dither_thresholds(*image.shape[:2])
        t = t[:, :, None] if image.ndim == 3 else t
        return np.clip(np.floor(image.astype(np.float32) * np.float32(scale) + t),
                       0, scale).astype(like.dtype)
    return image.astype(like.dtype)


def to_uint8(image):
    """uint8 of an image spacp accepts, channels as they are (uint8 passes uncopied)."""
    image = np.asarray(image)
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    return np.clip(np.floor(image * 255.0 + 0.5), 0, 255).astype(np.uint8)


def to_rgb_uint8(image):
    """uint8 RGB ``(H, W, 3)`` of an image spacp accepts (grey repeated into 3 channels)."""
    image = to_uint8(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return image


def to_lab(rgb01):
    """CIE Lab (float32, L in [0, 100]) of float32 RGB in [0, 1] (OpenCV's conversion)."""
    return cv2.cvtColor(rgb01, cv2.COLOR_RGB2Lab)


def grey255(rgb01):
    """Grey in 8-bit units (float64) of float RGB in [0, 1], the same linear map for every
    pixel (OpenCV's cvtColor rounds its SIMD and scalar paths differently, which would put
    a faint texture into flat regions)."""
    return rgb01 @ _GREY_WEIGHTS


@dataclass(frozen=True, eq=False)
class Pixels:
    """One checked image and its conversions, made once for every stage that needs them.

    Attributes
    ----------
    image : ndarray
        The image as the caller passed it (checked, not copied).
    rgb : ndarray of float32, shape (H, W, 3)
        RGB in [0, 1].
    lab : ndarray of float32, shape (H, W, 3)
        CIE Lab of ``rgb``.
    """

    image: np.ndarray
    rgb: np.ndarray
    lab: np.ndarray

    @property
    def shape(self):
        """``(H, W)``."""
        return self.rgb.shape[:2]


def prepare(image):
    """The :class:`Pixels` of one checked image: float RGB and Lab, each computed once."""
    rgb = to_float_rgb(image)
    return Pixels(image, rgb, to_lab(rgb))
