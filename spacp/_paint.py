"""The compiled kernels of painting (orchestrated by :mod:`spacp.synthesis`): the atlas of
patches, and where every pixel samples it."""

from numba import njit


@njit(cache=True, nogil=True)
def fill_atlas(patches, per_row, atlas):
    """Tile the patches into the atlas, each with a one-pixel replicated border."""
    n, size = patches.shape[0], patches.shape[1]
    tile = size + 2
    for k in range(n):
        oy, ox = (k // per_row) * tile, (k % per_row) * tile
        for i in range(tile):
            si = min(max(i - 1, 0), size - 1)
            for j in range(tile):
                sj = min(max(j - 1, 0), size - 1)
                for c in range(3):
                    atlas[oy + i, ox + j, c] = patches[k, si, sj, c]


@njit(cache=True, nogil=True)
def paint_maps(labels, bbox, size, per_row, map_x, map_y):
    """For every pixel, where in the atlas its superpixel's patch is sampled: the patch
    resized to the bounding box (pixel-centre convention of cv2.resize)."""
    h, w = labels.shape
    tile = size + 2
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            r0, c0, r1, c1 = bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3]
            u = (x - c0 + 0.5) * size / (c1 - c0) - 0.5
            v = (y - r0 + 0.5) * size / (r1 - r0) - 0.5
            u = min(max(u, -0.5), size - 0.5)
            v = min(max(v, -0.5), size - 0.5)
            map_x[y, x] = (k % per_row) * tile + 1.0 + u
            map_y[y, x] = (k // per_row) * tile + 1.0 + v
