"""Patches in and out of superpixels: word patches for learning, painting for prediction.

Decision 6 of the reference: the patch of a superpixel is its bounding-box crop resized to
P x P (bilinear, the sample grid of ``cv2.resize``), with the superpixel's mask resized the
same way (nearest) as the weight of every patch pixel; a word patch is the weighted mean of
its superpixels' patches. Synthesis resizes a patch back to a superpixel's bounding box
(bilinear) and writes it into the pixels of the superpixel. Both are vectorised over all
superpixels of an image: one ``cv2.remap`` call samples every patch, another paints every
pixel from an atlas of patches.
"""

import cv2
import numpy as np

from ._paint import fill_atlas, paint_maps
from ._validation import check_float_rgb

_MAX_COLS = 4096  # columns of the remap maps and the atlas (cache-friendly rows)
_SHRT_MAX = 32767  # cv2.remap maps and sources must stay below this in each dimension


def _remap_points(src, xs, ys, interpolation):
    """Sample ``src`` at arbitrary many points (xs, ys: 1-D float32) with cv2.remap, in
    maps of at most ``_MAX_COLS`` columns and fewer than ``_SHRT_MAX`` rows each."""
    n = xs.size
    per_call = _MAX_COLS * (_SHRT_MAX - 1)
    if n > per_call:
        return np.concatenate([_remap_points(src, xs[a:a + per_call], ys[a:a + per_call],
                                             interpolation) for a in range(0, n, per_call)])
    cols = min(_MAX_COLS, max(1, n))
    rows = -(-n // cols)
    pad = rows * cols - n
    mx = np.concatenate([xs, np.zeros(pad, np.float32)]).reshape(rows, cols)
    my = np.concatenate([ys, np.zeros(pad, np.float32)]).reshape(rows, cols)
    out = cv2.remap(src, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape((rows * cols,) + src.shape[2:])[:n]


def _grid(segmentation, size):
    """Sample coordinates (x, y) of the P x P grid over every superpixel's bounding box, as
    ``cv2.resize`` of the crop samples it (pixel centres, clamped to the crop)."""
    b = segmentation.bbox.astype(np.float32)
    steps = (np.arange(size, dtype=np.float32) + 0.5) / size
    ys = b[:, 0, None] + steps[None, :] * (b[:, 2] - b[:, 0])[:, None] - 0.5  # (n, P)
    xs = b[:, 1, None] + steps[None, :] * (b[:, 3] - b[:, 1])[:, None] - 0.5
    ys = np.clip(ys, b[:, 0, None], b[:, 2, None] - 1)
    xs = np.clip(xs, b[:, 1, None], b[:, 3, None] - 1)
    gx = np.broadcast_to(xs[:, None, :], (len(b), size, size))
    gy = np.broadcast_to(ys[:, :, None], (len(b), size, size))
    return gx.ravel(), gy.ravel()


def _mask_weights(segmentation, size):
    """The superpixel mask resized to P x P (nearest, pixel-centre convention:
    source index floor((j + 1/2) * extent / P))."""
    b = segmentation.bbox
    j2 = 2 * np.arange(size) + 1
    iy = b[:, 0, None] + (j2[None, :] * (b[:, 2] - b[:, 0])[:, None]) // (2 * size)  # (n, P)
    ix = b[:, 1, None] + (j2[None, :] * (b[:, 3] - b[:, 1])[:, None]) // (2 * size)
    at = segmentation.labels[iy[:, :, None], ix[:, None, :]]  # (n, P, P)
    return (at == np.arange(len(b))[:, None, None]).astype(np.float32)


def extract_patches(image, segmentation, size=16):
    """The P x P patch and mask weight of every superpixel.

    Parameters
    ----------
    image : ndarray of float32, shape (H, W, 3)
        The image in [0, 1].
    segmentation : Segmentation
    size : int, default=16

    Returns
    -------
    patches : ndarray of float32, shape (n_segments, P, P, 3)
    weights : ndarray of float32, shape (n_segments, P, P)
        1 where the resized mask covers the patch pixel, else 0.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.types import Segmentation
    >>> from spacp.synthesis import extract_patches
    >>> image = np.zeros((4, 4, 3), np.float32); image[:, 2:] = 1.0
    >>> seg = Segmentation.from_labels(image, np.array([[0, 0, 1, 1]] * 4))
    >>> patches, weights = extract_patches(image, seg, size=2)
    >>> patches[:, :, :, 0].tolist(), weights.sum(axis=(1, 2)).tolist()
    ([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]]], [4.0, 4.0])
    """
    return _extract_patches(check_float_rgb(image, segmentation.labels.shape), segmentation,
                            size)


def _extract_patches(image, segmentation, size):
    """:func:`extract_patches` of an image already checked (contiguous float32 RGB of the
    labels' size): the vocabulary's and the aligned patches' hot path."""
    n = segmentation.n_segments
    gx, gy = _grid(segmentation, size)
    patches = _remap_points(image, gx, gy, cv2.INTER_LINEAR)
    return patches.reshape(n, size, size, 3), _mask_weights(segmentation, size)


def paint(segmentation, patches, words=None):
    """Synthesise an image: every superpixel filled with its patch resized to its bounding box.

    Parameters
    ----------
    segmentation : Segmentation
    patches : ndarray of float32, shape (n_segments, P, P, 3) or (n_words, P, P, 3)
        The patch of every superpixel, in [0, 1]; with ``words``, a table of patches.
    words : ndarray of int, shape (n_segments,), optional
        Superpixel ``k`` is painted with ``patches[words[k]]`` (the same image as
        ``paint(segmentation, patches[words])``, without gathering the copy).

    Returns
    -------
    ndarray of float32, shape (H, W, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.types import Segmentation
    >>> from spacp.synthesis import paint
    >>> seg = Segmentation.from_labels(np.zeros((2, 4)), np.array([[0, 0, 1, 1]] * 2))
    >>> patches = np.stack([np.full((4, 4, 3), 0.2), np.full((4, 4, 3), 0.9)]).astype(np.float32)
    >>> paint(seg, patches)[:, :, 0].astype(float).round(2).tolist()
    [[0.2, 0.2, 0.9, 0.9], [0.2, 0.2, 0.9, 0.9]]
    """
    patches = np.asarray(patches)
    if patches.ndim != 4 or patches.shape[1] != patches.shape[2] or patches.shape[3] != 3:
        raise ValueError(f"patches must have shape (n_segments, P, P, 3), got {patches.shape}")
    n, size = segmentation.n_segments, patches.shape[1]
    if words is None:
        if len(patches) != n:
            raise ValueError(f"{len(patches)} patches for {n} superpixels")
        words = np.arange(n)
    else:
        words = np.asarray(words)
        if words.shape != (n,) or words.dtype.kind not in "iu":
            raise ValueError(f"words must be {n} integers, one a superpixel, got "
                             f"{words.dtype} of shape {words.shape}")
        if n and (words.min() < 0 or words.max() >= len(patches)):
            raise ValueError(f"words must index the {len(patches)} patches, got values "
                             f"{words.min()}..{words.max()}")
    # an atlas of tiles, each patch with a one-pixel replicated border so that bilinear
    # sampling never mixes two patches; then one remap paints every pixel from its tile
    tile = size + 2
    per_row = max(1, min(n, _MAX_COLS // tile))
    rows = -(-n // per_row)
    if rows * tile >= _SHRT_MAX or per_row * tile >= _SHRT_MAX:  # wider rows, if they fit
        per_row = max(1, min(n, (_SHRT_MAX - 1) // tile))
        rows = -(-n // per_row)
        if rows * tile >= _SHRT_MAX or per_row * tile >= _SHRT_MAX:
            raise ValueError(f"{n} patches of {size}x{size} pixels do not fit in one atlas "
                             f"below OpenCV's limit of {_SHRT_MAX} pixels a side; use a "
                             "smaller patch_size or fewer superpixels")
    atlas = np.empty((rows * tile, per_row * tile, 3), np.float32)
    fill_atlas(np.ascontiguousarray(patches, np.float32), words.astype(np.int64, copy=False),
               per_row, atlas)
    h, w = segmentation.labels.shape
    map_x = np.empty((h, w), np.float32)
    map_y = np.empty((h, w), np.float32)
    paint_maps(segmentation.labels, segmentation.bbox, size, per_row, map_x, map_y)
    return cv2.remap(atlas, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
