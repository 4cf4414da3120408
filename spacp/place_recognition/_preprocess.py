"""OpenSeqSLAM's image preprocessing: grey conversion, thumbnails, patch normalisation."""

import cv2
import numpy as np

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
    >>> from spacp.place_recognition._preprocess import patch_normalise
    >>> img = np.arange(64, dtype=np.uint8).reshape(8, 8)
    >>> np.unique(patch_normalise(img))
    array([125, 126, 127, 128, 129], dtype=uint8)
    """
    images = np.asarray(images)
    h, w = images.shape[-2:]
    nh, nw = h // patch_size, w // patch_size
    out = images.astype(np.uint8, copy=True)
    if nh == 0 or nw == 0:
        return out
    lead = images.shape[:-2]
    core = images[..., : nh * patch_size, : nw * patch_size].astype(np.float64)
    blocks = core.reshape(lead + (nh, patch_size, nw, patch_size))
    mean = blocks.mean(axis=(-3, -1), keepdims=True)
    std = blocks.std(axis=(-3, -1), ddof=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = 127.0 + _matlab_round((blocks - mean) / std)
    z = np.where(np.isnan(z), 0.0, np.clip(z, 0, 255))
    out[..., : nh * patch_size, : nw * patch_size] = z.reshape(core.shape).astype(np.uint8)
    return out
