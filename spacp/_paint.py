"""The compiled kernels of painting (orchestrated by :mod:`spacp.synthesis`): the atlas of
patches, and where every pixel samples it."""

import numpy as np
from numba import njit

from ._slic import run_end


@njit(cache=True, nogil=True)
def fill_atlas(patches, words, per_row, atlas):
    """Tile ``patches[words[k]]`` for k = 0, 1, ... into the atlas, each with a one-pixel
    replicated border (the table is read in place, never gathered into a copy): every tile
    row is the patch row, contiguous, between its first and last pixel repeated."""
    size = patches.shape[1]
    tile = size + 2
    for k in range(words.shape[0]):
        src = patches[words[k]]
        oy, ox = (k // per_row) * tile, (k % per_row) * tile
        for i in range(tile):
            row = src[min(max(i - 1, 0), size - 1)]
            out = atlas[oy + i]
            for c in range(3):
                out[ox, c] = row[0, c]
                out[ox + tile - 1, c] = row[size - 1, c]
            for j in range(size):
                for c in range(3):
                    out[ox + 1 + j, c] = row[j, c]


@njit(cache=True, nogil=True)
def paint_maps(labels, bbox, size, per_row, map_x, map_y):
    """For every pixel, where in the atlas its superpixel's patch is sampled: the patch
    resized to the bounding box (pixel-centre convention of cv2.resize). A run of equal
    labels along a row at a time: its row coordinate once, its columns in a loop that
    vectorises (the same divisions, so the same maps)."""
    h, w = labels.shape
    tile = size + 2
    for y in range(h):
        row = labels[y]
        x0 = 0
        while x0 < w:
            k, x1 = row[x0], run_end(row, x0)
            r0, c0, r1, c1 = bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3]
            v = (y - r0 + 0.5) * size / (r1 - r0) - 0.5
            v = min(max(v, -0.5), size - 0.5)
            my = (k // per_row) * tile + 1.0 + v
            ox = (k % per_row) * tile + 1.0
            for x in range(x0, x1):
                u = (x - c0 + 0.5) * size / (c1 - c0) - 0.5
                u = min(max(u, -0.5), size - 0.5)
                map_x[y, x] = ox + u
                map_y[y, x] = my
            x0 = x1


@njit(cache=True, nogil=True)
def unit_to_integer(image, scale, out, thresholds, dither):
    """``floor(clip(image, 0, 1) * scale + 0.5)`` into ``out`` (uint8 or uint16), in float32
    as numpy computes it, in one pass instead of four (``image`` float32 (H, W, C),
    C-contiguous); with ``dither``, ``+ thresholds[y % 8, x % 8]`` instead of ``+ 0.5``
    (ordered dithering, clipped to [0, scale])."""
    h, w, c = image.shape
    s = np.float32(scale)
    half = np.float32(0.5)
    for y in range(h):
        for x in range(w):
            t = thresholds[y % 8, x % 8] if dither else half
            for k in range(c):
                v = image[y, x, k]
                v = np.float32(0.0) if v < 0 else (np.float32(1.0) if v > 1 else v)
                out[y, x, k] = min(max(np.floor(v * s + t), np.float32(0.0)), s)
