"""The built-in route: a procedurally rendered train ride under several conditions.

The camera looks out of the side window of a train. The scene is built from layers at
different depths (sky, mountains, forested hills, a forest line, houses and boulders, the
ground with lakes and fields, the track embankment); each layer moves with the camera at a
speed that falls with its depth, so consecutive frames overlap with parallax. Every pixel
carries a *material*; a condition (season) colours every material in its own way
(grass turns to snow, foliage to orange or bare branches, water to ice, the sky to
overcast, snow settles on the upper surfaces of roofs, rocks and conifers), and every
condition sees the route slightly misaligned, with its own noise, as the GPS-interpolated
alignment of Nordland does.

The geometry is a pure function of the camera position and ``random_state`` (hashed
value noise, no period), so the route never repeats and any frame can be rendered on its
own: :func:`make_route` can also return lazily rendered sequences for long routes.
"""

import functools
import numbers

import cv2
import numpy as np
from sklearn.utils._param_validation import validate_params

from .._io import check_image_pixels
from .._sequence import AlignedDataset, ImageSequence
from .._validation import IntInterval, RealInterval, check_size
from ._noise import fbm, hash01

__all__ = ["make_route", "CONDITIONS"]

#: The conditions :func:`make_route` can render.
CONDITIONS = ("spring", "summer", "fall", "winter", "night")

# ----------------------------------------------------------------------------- materials
SKY, MOUNTAIN, HILL, WATER, GRASS, FIELD, CONIFER, DECIDUOUS, TRUNK = range(9)
WALL, ROOF, WINDOW, ROCK, GRAVEL = range(9, 14)
_N_MATERIALS = 14
_CATCHES_SNOW = np.zeros(_N_MATERIALS, bool)
_CATCHES_SNOW[[CONIFER, DECIDUOUS, WALL, ROOF, ROCK, HILL]] = True
_ON_GROUND = np.zeros(_N_MATERIALS, bool)
_ON_GROUND[[WATER, GRASS, FIELD, GRAVEL]] = True

# texture frequency (along the layer, across it) for every material, in world units
_TEX_FREQ = np.array(
    [
        (0.0, 0.0),  # sky: textured per condition (clouds)
        (0.1, 0.6),  # mountain rock: strata
        (1.2, 2.5),  # far forested hills
        (0.6, 14.0),  # water: long horizontal ripples
        (3.0, 2.0),  # grass
        (0.9, 7.0),  # field: furrows
        (6.0, 9.0),  # conifer needles
        (7.0, 7.0),  # deciduous foliage
        (25.0, 3.0),  # trunk bark
        (1.5, 22.0),  # wall planks (horizontal boards)
        (9.0, 2.5),  # roof tiles
        (4.0, 4.0),  # window
        (5.0, 5.0),  # rock
        (14.0, 10.0),  # gravel
    ],
    dtype=np.float32,
)
_HAZE = np.array([0, 0.5, 0.3, 0.08, 0, 0, 0.05, 0.05, 0.05, 0, 0, 0, 0, 0], np.float32)

# layer depths, expressed as the image speed relative to the nearest ground (0..1)
_HORIZON = 0.50
_S_SKY, _S_MOUNTAIN, _S_HILL = 0.004, 0.03, 0.09
_HOUSE_BASE, _GRAVEL_TOP = 0.80, 0.91
# tree rows: (base row, cell width, tree height, sparsity, seed offset)
_TREE_ROWS = ((0.60, 0.22, 0.9, 0.0, 5), (0.70, 0.45, 1.0, 0.45, 9))


def _ROWS(h):
    return ((np.arange(h, dtype=np.float32) + 0.5) / h)[:, None]


def _speed(v):
    return np.maximum((v - _HORIZON) / (1.0 - _HORIZON), 0.03)


# ------------------------------------------------------------------------------ palettes
def _rgb(*hexes):
    return [tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)) for h in hexes]


# for every condition and material: two colours mixed by the material's texture
_PALETTES = {
    "summer": {
        SKY: _rgb("5d8fd0", "f4f6fa"),
        MOUNTAIN: _rgb("5e6670", "8e959c"),
        HILL: _rgb("2f4a2e", "4f6d42"),
        WATER: _rgb("1f3f66", "6d93c0"),
        GRASS: _rgb("4e7d2c", "86a83e"),
        FIELD: _rgb("9fa646", "c9b55e"),
        CONIFER: _rgb("173a1f", "2f5a2c"),
        DECIDUOUS: _rgb("2f6b23", "6fa23a"),
        TRUNK: _rgb("3b2c22", "6a5646"),
        ROOF: _rgb("3a3a3e", "5d5658"),
        WINDOW: _rgb("1c2430", "47566a"),
        ROCK: _rgb("6b6b66", "a3a199"),
        GRAVEL: _rgb("5e554c", "9a8e80"),
    },
    "spring": {
        SKY: _rgb("7fa6d8", "eef2f8"),
        MOUNTAIN: _rgb("646b74", "959ba2"),
        HILL: _rgb("3d4f35", "62704a"),
        WATER: _rgb("2a4868", "7f9fc4"),
        GRASS: _rgb("6b7a3a", "a3ae58"),
        FIELD: _rgb("5a4530", "7d6448"),
        CONIFER: _rgb("1c3d22", "355c30"),
        DECIDUOUS: _rgb("6c9a3c", "b7d070"),
        TRUNK: _rgb("3e3026", "6e5a4a"),
        ROOF: _rgb("3a3a3e", "5d5658"),
        WINDOW: _rgb("1c2430", "4d5c70"),
        ROCK: _rgb("6d6d68", "a5a39b"),
        GRAVEL: _rgb("5e554c", "9a8e80"),
    },
    "fall": {
        SKY: _rgb("8c97a6", "c9ced6"),
        MOUNTAIN: _rgb("4f555c", "7b8188"),
        HILL: _rgb("5a4a2a", "7c5f30"),
        WATER: _rgb("242f3a", "56626f"),
        GRASS: _rgb("6e6a34", "a08f4a"),
        FIELD: _rgb("5d4630", "8a6d4c"),
        CONIFER: _rgb("14301a", "2a4a27"),
        DECIDUOUS: _rgb("b5521c", "e3a93a"),
        TRUNK: _rgb("2e241d", "54463a"),
        ROOF: _rgb("2f2f33", "4d4749"),
        WINDOW: _rgb("161c26", "3a4656"),
        ROCK: _rgb("55554f", "85847d"),
        GRAVEL: _rgb("4c443c", "7c7166"),
    },
    "winter": {
        SKY: _rgb("b9c0c9", "dde1e6"),
        MOUNTAIN: _rgb("6f757d", "a1a6ad"),
        HILL: _rgb("6a7166", "a8aea8"),
        WATER: _rgb("a9b7c2", "dfe6ec"),  # ice
        GRASS: _rgb("7a6f52", "9b8d66"),  # where the snow leaves it
        FIELD: _rgb("6d5f4a", "8d7e66"),
        CONIFER: _rgb("17301f", "2b4630"),
        DECIDUOUS: _rgb("3f3832", "6c625a"),  # bare branches
        TRUNK: _rgb("2d2620", "51463d"),
        ROOF: _rgb("34343a", "55505a"),
        WINDOW: _rgb("1a2230", "3f4c5e"),
        ROCK: _rgb("5a5a57", "8c8b86"),
        GRAVEL: _rgb("4e4842", "7a7169"),
    },
}
_PALETTES["night"] = _PALETTES["summer"]
_WALLS = np.array(_rgb("8e2a22", "c49a3c", "e6e2d6", "5b3a29", "3f5e6e"), np.float32)
_SNOW = np.array(_rgb("c7d2de", "f7f9fc"), np.float32)

# fraction of a material that snow covers (before the upper-surface bonus)
_SNOW_COVER = {
    "spring": {GRASS: 0.08, FIELD: 0.05, GRAVEL: 0.05, ROCK: 0.05},
    "summer": {},
    "night": {},
    "fall": {ROCK: 0.0},
    # calibrated so that the route is about as hard as the real Nordland frames at 64x32:
    # direct SeqSLAM ds=10 about 0.6 and a single frame's nearest neighbour across the
    # seasons about 0.3 (Nordland: 0.83 and 0.22); twice this cover leaves a nearly
    # uniform white winter that no direct matcher finds (docs/experiments.md)
    "winter": {
        GRASS: 0.40, FIELD: 0.42, GRAVEL: 0.30, ROCK: 0.15, ROOF: 0.39, CONIFER: 0.19,
        DECIDUOUS: 0.05, WALL: 0.0, HILL: 0.37, WATER: 0.24,
    },
}
_WINTER_UPPER_BONUS = 0.24  # more snow on upper surfaces (roofs, tree tops) in winter
_SNOW_TEXTURE = 0.3  # how much of the ground's texture shows through the snow
_SHADOW = {"spring": 0.3, "summer": 0.45, "fall": 0.2, "winter": 0.0, "night": 0.0}
_SNOWLINE = {"spring": 0.45, "summer": 0.82, "night": 0.82, "fall": 0.7, "winter": -1.0}
# global look of a condition: gain, tint, contrast, haze colour, sensor noise (std, [0, 1])
_LOOK = {
    "spring": (1.0, (1.0, 1.0, 1.0), 1.0, "c8d6e6", 0.010),
    "summer": (1.05, (1.03, 1.0, 0.95), 1.1, "b8cde6", 0.010),
    "fall": (0.82, (1.02, 0.98, 0.94), 0.9, "a7adb5", 0.014),
    "winter": (0.9, (0.94, 0.98, 1.05), 0.8, "cfd4da", 0.014),
    "night": (0.45, (0.7, 0.8, 1.25), 1.0, "101826", 0.030),
}


# ------------------------------------------------------------------------------ geometry
class _Scene:
    """Condition-independent description of one frame: what is where."""

    __slots__ = ("altitude", "haze", "material", "obj", "tex", "upper", "x", "y")


def _cells(x, cell, seed, n):
    """Per-column parameters of the objects of the cells around world position ``x``.

    Returns, for the three cells ``floor(x / cell) - 1 .. + 1``, an array of shape
    (3, n, len(x)) of uniform hashes and the cell indices (3, len(x)).
    """
    base = np.floor(x / cell).astype(np.int64)
    idx = base[None, :] + np.arange(-1, 2)[:, None]
    params = np.stack([hash01(idx, k, seed) for k in range(n)], axis=1)
    return params, idx


def _region(x, seed):
    """Slowly varying landscape type along the route: (forest, lakes, farmland, town)."""
    r = fbm(x / 30.0, 0.5, seed + 11, octaves=2)
    town = np.clip((r - 0.56) * 6.0, 0, 1)
    farm = np.clip(1 - np.abs(r - 0.5) * 7.0, 0, 1)
    forest = np.clip((0.42 - r) * 5.0, 0, 1) + 0.25
    lake = fbm(x / 19.0, 3.5, seed + 12, octaves=2)
    return forest, np.clip((lake - 0.5) * 4.0, 0, 1), farm, town


class _Canvas:
    """The frame being drawn: every pixel's material, world coordinates (x, y), object
    hash and altitude, painted back to front."""

    def __init__(self, position, height, width):
        h, w = height, width
        self.h = h
        self.position = position
        self.v = ((np.arange(h, dtype=np.float32) + 0.5) / h)[:, None]  # (h, 1)
        self.col = ((np.arange(w, dtype=np.float32) + 0.5 - w / 2) / h)[None, :]  # (1, w)
        self.shape = (h, w)
        self.mat = np.full(self.shape, SKY, np.uint8)
        self.X = np.broadcast_to(self.col / 0.5 + position * _S_SKY, self.shape).copy()
        self.Y = np.broadcast_to(self.v, self.shape).copy()
        self.obj = np.zeros(self.shape, np.float32)
        self.altitude = np.zeros(self.shape, np.float32)

    def paint(self, mask, m, x, y, o=None, rows=slice(None)):
        """Paint material ``m`` where ``mask`` (over ``rows``) with its world coordinates."""
        band = (rows, slice(None))
        bshape = mask.shape
        self.mat[band][mask] = m if np.isscalar(m) else np.broadcast_to(m, bshape)[mask]
        self.X[band][mask] = np.broadcast_to(x, bshape)[mask]
        self.Y[band][mask] = np.broadcast_to(y, bshape)[mask]
        if o is not None:
            self.obj[band][mask] = np.broadcast_to(o, bshape)[mask]

    def rows_between(self, top, bottom):
        r0 = int(np.clip(np.floor(top * self.h), 0, self.h))
        r1 = int(np.clip(np.ceil(bottom * self.h), r0, self.h))
        return slice(r0, r1)


def _render_scene(position, height, width, seed):
    """What is where in the frame at ``position``: relief, ground, trees, rocks and houses
    painted back to front, then the texture, the upper surfaces and the haze."""
    canvas = _Canvas(position, height, width)
    _paint_relief(canvas, seed)
    _paint_ground(canvas, seed)
    for row in _TREE_ROWS:
        _paint_trees(canvas, seed, *row)
    _paint_near_row(canvas, seed)
    return _scene(canvas, seed)


def _paint_relief(c, seed):
    """Mountains and forested hills: silhouettes from 1-D noise along their own axis."""
    v, col = c.v, c.col
    xm = c.position + col[0] / _S_MOUNTAIN
    top = _HORIZON - 0.07 - 0.25 * fbm(xm / 14.0, 0.0, seed + 1, octaves=4)
    mask = v >= top[None, :]
    c.paint(mask, MOUNTAIN, xm[None, :], (_HORIZON - v) * 40.0)
    c.altitude[mask] = np.broadcast_to((_HORIZON - v) / 0.32, c.shape)[mask]
    xh = c.position + col[0] / _S_HILL
    top = _HORIZON - 0.03 - 0.12 * fbm(xh / 5.0, 0.0, seed + 2, octaves=3)
    c.paint(v >= top[None, :], HILL, xh[None, :], (_HORIZON - v) / _S_HILL)


def _paint_ground(c, seed):
    """The ground: perspective rows; lakes and fields by region (smooth fields, so they are
    evaluated on a coarse grid and interpolated)."""
    h, w = c.shape
    v, col, position = c.v, c.col, c.position
    s = _speed(v)
    ground = np.broadcast_to(v > _HORIZON, c.shape)
    ch, cw = max(2, h // 4), max(2, w // 4)
    vc = ((np.arange(ch, dtype=np.float32) + 0.5) / ch)[:, None]
    cc = ((np.arange(cw, dtype=np.float32) + 0.5) / cw * w - w / 2) / h
    sc = _speed(vc)
    xc, zc = position + cc[None, :] / sc, np.broadcast_to(1.0 / sc, (ch, cw))
    _, lake_r, farm_r, _ = _region(xc, seed)
    lake = fbm(xc / 4.0, zc / 2.5, seed + 3, octaves=3) + 0.5 * lake_r
    fields = fbm(xc / 2.5, zc / 1.5, seed + 4, octaves=2) + 0.5 * farm_r
    lake = cv2.resize(lake, (w, h), interpolation=cv2.INTER_LINEAR)
    fields = cv2.resize(fields, (w, h), interpolation=cv2.INTER_LINEAR)
    water = ground & (lake > 0.84) & (v < 0.86)
    field_ = ground & ~water & (fields > 0.8)
    gmat = np.where(water, WATER, np.where(field_, FIELD, GRASS)).astype(np.uint8)
    gmat[np.broadcast_to(v >= _GRAVEL_TOP, c.shape)] = GRAVEL
    c.paint(ground, gmat, position + col / s, 1.0 / s)


def _paint_trees(c, seed, base, cell, scale, sparsity, tseed):
    """One row of trees, conifers and deciduous (the nearer row sparser)."""
    s_f = float(_speed(base))
    rows = c.rows_between(base - 1.3 * scale * s_f, base + 0.02 * s_f)
    xf = c.position + c.col[0] / s_f
    yf = (base - c.v[rows]) / s_f  # height above the tree base, world units
    dens = np.clip(_region(xf, seed)[0] - sparsity, 0.03, 0.97)
    params, idx = _cells(xf, cell, seed + tseed, 5)
    for k in range(3):
        p = params[k]
        present = (p[0] < dens)[None, :]
        centre = (idx[k] + 0.5 + 0.5 * (p[1] - 0.5)) * cell
        height_t = (scale * (0.55 + 0.7 * p[2]))[None, :]
        conifer = (p[3] < 0.35 + 0.4 * dens)[None, :]
        dx = np.abs(xf - centre)[None, :]
        rel = yf / height_t
        cone = (rel >= 0) & (rel <= 1) & (dx < 0.22 * height_t * (1 - rel) + 0.01)
        crown = ((dx / (0.34 * height_t)) ** 2 + ((rel - 0.62) / 0.38) ** 2) < 1
        trunk = (dx < 0.03 * scale) & (rel >= -0.02) & (rel < 0.45)
        tree = present & np.where(conifer, cone, crown)
        c.paint(present & trunk & ~tree, TRUNK, xf[None, :], yf, rows=rows)
        kind = np.where(conifer, CONIFER, DECIDUOUS).astype(np.uint8)
        c.paint(tree, kind, xf[None, :], yf, p[4][None, :], rows=rows)


def _paint_near_row(c, seed):
    """Boulders and houses on the near row (houses mostly in towns)."""
    s_h = float(_speed(_HOUSE_BASE))
    rows = c.rows_between(_HOUSE_BASE - 0.85 * s_h, _HOUSE_BASE + 0.05 * s_h)
    xh = c.position + c.col[0] / s_h
    yh = (_HOUSE_BASE - c.v[rows]) / s_h
    town = _region(xh, seed)[3]
    params, idx = _cells(xh, 0.7, seed + 6, 5)
    for k in range(3):
        p = params[k]
        dx = (xh - (idx[k] + 0.5 + 0.4 * (p[1] - 0.5)) * 0.7)[None, :]
        rock = (p[0] < 0.12 + 0.1 * (1 - town))[None, :]
        rx = (0.06 + 0.12 * p[2])[None, :]
        ry = rx * (0.55 + 0.4 * p[3])[None, :]
        inside = ((dx / rx) ** 2 + ((yh + 0.02) / ry) ** 2 < 1) & (yh >= -0.04)
        c.paint(rock & inside, ROCK, xh[None, :], yh, p[4][None, :], rows=rows)
    params, idx = _cells(xh, 1.5, seed + 7, 6)
    for k in range(3):
        _paint_house(c, seed, params[k], idx[k], xh, yh, town, rows)


def _paint_house(c, seed, p, idx, xh, yh, town, rows):
    """The house of one cell (if its hash puts one there): wall, windows (each lit or not
    at night, its own hash) and roof."""
    present = (p[0] < 0.04 + 0.85 * town)[None, :]
    half = (0.28 + 0.22 * p[2])[None, :]
    wall_h = (0.28 + 0.22 * p[3])[None, :]
    roof_h = (0.14 + 0.16 * p[4])[None, :]
    dx = (xh - (idx + 0.5 + 0.3 * (p[1] - 0.5)) * 1.5)[None, :]
    adx = np.abs(dx)
    in_wall = present & (adx < half) & (yh >= 0) & (yh < wall_h)
    roof_rel = (yh - wall_h) / roof_h
    in_roof = present & (roof_rel >= 0) & (roof_rel < 1) & (adx < (half + 0.05) * (1 - roof_rel))
    column = np.floor((dx + half) / 0.2)
    wx = dx + half - column * 0.2
    wy = yh / wall_h
    window = in_wall & (wx > 0.07) & (wx < 0.15) & (wy > 0.35) & (wy < 0.78) & (adx < half - 0.06)
    c.paint(in_wall, WALL, dx, yh, p[5][None, :], rows=rows)
    lit = hash01(column.astype(np.int64), idx[None, :], seed + 8)
    c.paint(window, WINDOW, dx, yh, lit, rows=rows)
    c.paint(in_roof, ROOF, dx, yh, p[5][None, :], rows=rows)


def _scene(c, seed):
    """The :class:`_Scene` of a painted canvas: texture (smooth noise plus a grain fixed to
    the world, per material frequencies), upper surfaces (pixels whose neighbour a little
    above is of another material) and haze."""
    scene = _Scene()
    mat = scene.material = c.mat
    scene.x, scene.y, scene.obj, scene.altitude = c.X, c.Y, c.obj, c.altitude
    freq = _TEX_FREQ[mat]
    fx, fy = c.X * freq[..., 0], c.Y * freq[..., 1] + mat * 13.0
    grain = hash01(np.floor(fx * 6.0), np.floor(fy * 6.0), seed + 19)
    scene.tex = 0.85 * fbm(fx, fy, seed + 20, octaves=2) + 0.15 * grain
    k = max(1, round(0.018 * c.h))
    above = np.empty_like(mat)
    above[:k] = 255
    above[k:] = mat[:-k]
    scene.upper = _CATCHES_SNOW[mat] & (above != mat)
    haze = _HAZE[mat]
    on_ground = _ON_GROUND[mat]
    haze[on_ground] += np.broadcast_to(np.clip(0.25 - (c.v - _HORIZON), 0, 0.25),
                                       c.shape)[on_ground]
    scene.haze = haze
    return scene


# ---------------------------------------------------------------------------- colouring
_LEVELS = 32  # texture levels of the colour lookup table


def _lut(condition):
    """(materials x texture levels x 3) colours of a condition: the palette's two colours
    mixed by the contrast-stretched texture."""
    c0 = np.zeros((_N_MATERIALS, 3), np.float32)
    c1 = np.zeros((_N_MATERIALS, 3), np.float32)
    for m, (a, b) in _PALETTES[condition].items():
        c0[m], c1[m] = a, b
    t = np.clip((np.linspace(0, 1, _LEVELS, dtype=np.float32) - 0.5) * 1.8 + 0.5, 0, 1)
    return c0[:, None] + (c1 - c0)[:, None] * t[None, :, None], c0, c1


_LUTS = {c: _lut(c) for c in CONDITIONS}


def _coarse(field_fn, scene, mask=None, factor=4):
    """Evaluate a smooth field on a coarse grid of world coordinates, then interpolate.

    Returns the field at the pixels of ``mask``, or everywhere if ``mask`` is None.
    """
    h, w = scene.material.shape
    small = (max(2, w // factor), max(2, h // factor))
    xs = cv2.resize(scene.x, small, interpolation=cv2.INTER_NEAREST)
    ys = cv2.resize(scene.y, small, interpolation=cv2.INTER_NEAREST)
    full = cv2.resize(field_fn(xs, ys), (w, h), interpolation=cv2.INTER_LINEAR)
    return full if mask is None else full[mask]


def _colour(scene, condition, seed):
    """The frame of ``scene`` under ``condition``: palette, then sky, houses, foliage,
    water, snow, and the light (cloud shadows, haze and the condition's look), in order."""
    cseed = seed * 31 + CONDITIONS.index(condition) * 1009 + 17
    lut, c0, c1 = _LUTS[condition]
    level = np.minimum((scene.tex * _LEVELS).astype(np.intp), _LEVELS - 1)
    img = np.take(lut.reshape(-1, 3), scene.material.astype(np.intp) * _LEVELS + level, axis=0)
    _colour_sky(img, scene, condition, cseed, c0, c1)
    sky_mean = c0[SKY] * 0.8 + c1[SKY] * 0.2
    _colour_houses(img, scene)
    _colour_foliage(img, scene, condition, seed, sky_mean)
    if condition != "winter":  # open water reflects the sky; winter ice: palette and snow
        water = scene.material == WATER
        img[water] = img[water] * 0.7 + sky_mean * 0.3
    _colour_snow(img, scene, condition, cseed)
    _colour_light(img, scene, condition, cseed)
    return img


def _colour_sky(img, scene, condition, cseed, c0, c1):
    """Clouds that differ with the weather of every condition."""
    sky = scene.material == SKY
    if sky.any():
        cloud = _coarse(lambda x, y: fbm(x * 2.2 + cseed % 97, y * 7.0, cseed + 1, octaves=4),
                        scene, sky, factor=4)
        cover = {"summer": 0.62, "spring": 0.55, "fall": 0.35, "winter": 0.2, "night": 0.7}
        amount = np.clip((cloud - cover[condition]) * 3.5, 0, 1)[:, None]
        base = c0[SKY] + (c1[SKY] - c0[SKY]) * (0.35 * scene.y[sky] / _HORIZON)[:, None]
        img[sky] = base * (1 - amount) + c1[SKY] * amount


def _colour_houses(img, scene):
    """Walls: the paint of every house; roofs of two kinds."""
    mat, tex = scene.material, scene.tex
    wall = mat == WALL
    if wall.any():
        wid = np.minimum((scene.obj[wall] * len(_WALLS)).astype(int), len(_WALLS) - 1)
        img[wall] = _WALLS[wid] * (0.82 + 0.18 * tex[wall])[:, None]
        roof = (mat == ROOF) & (scene.obj > 0.6)
        img[roof] = np.float32([0.45, 0.2, 0.16]) * (0.8 + 0.3 * tex[roof])[:, None]


def _colour_foliage(img, scene, condition, seed, sky_mean):
    """Per-tree tint; autumn colours; bare winter branches with the sky behind."""
    tex = scene.tex
    leaf = scene.material == DECIDUOUS
    o = scene.obj[leaf]
    if condition == "fall":
        hues = np.array(_rgb("c4431a", "e09b2d", "d8c23a", "8a6a2a", "5f7a2a"), np.float32)
        img[leaf] = hues[np.minimum((o * 5).astype(int), 4)] * (0.65 + 0.45 * tex[leaf])[:, None]
    elif condition == "winter":
        fine = fbm(scene.x[leaf] * 40.0, scene.y[leaf] * 40.0, seed + 21, octaves=1)
        img[leaf] = np.where((fine > 0.56)[:, None], img[leaf], sky_mean)
    else:
        leaves = img[leaf] * (0.85 + 0.3 * o)[:, None]
        if condition == "spring":
            leaves[(o > 0.8) & (tex[leaf] > 0.62)] = (0.93, 0.86, 0.9)  # blossom
        img[leaf] = leaves


def _colour_snow(img, scene, condition, cseed):
    """Condition-specific patches, more on upper surfaces, by altitude on mountains."""
    mat, tex = scene.material, scene.tex
    cover_m = np.zeros(_N_MATERIALS, np.float32)
    for m, c in _SNOW_COVER[condition].items():
        cover_m[m] = c
    bonus = _WINTER_UPPER_BONUS if condition == "winter" else 0.0
    cand = (cover_m[mat] > 0) | (mat == MOUNTAIN)
    if bonus:
        cand |= scene.upper
    patches = _coarse(lambda x, y: fbm(x * 3.0 + cseed % 89, y * 3.0, cseed + 2, octaves=3),
                      scene, cand, factor=2)
    m_c = mat[cand]
    on_m = m_c == MOUNTAIN
    snow = (patches + bonus * scene.upper[cand] > 1.0 - cover_m[m_c]) & ~on_m
    rel = scene.altitude[cand] + 0.35 * (patches - 0.5) + 0.25 * (tex[cand] - 0.5)
    snow |= on_m & (rel > _SNOWLINE[condition])
    if condition == "winter":
        snow &= ~(on_m & (tex[cand] > 0.74))  # steep dark rock stays free
    k = _SNOW_TEXTURE
    tone = (np.clip(patches[snow] * 1.6 - 0.3, 0, 1) * (1 - k) + tex[cand][snow] * k)[:, None]
    where = np.flatnonzero(cand.ravel())[snow]
    img.reshape(-1, 3)[where] = _SNOW[0] + (_SNOW[1] - _SNOW[0]) * tone


def _colour_light(img, scene, condition, cseed):
    """Shadows of clouds drifting over the land (their own pattern in every condition),
    aerial perspective, then the global look of the condition as one affine map; at night
    the train's lights falling off with depth, and lit windows."""
    mat = scene.material
    hz = scene.haze
    light = 1.0 - hz
    shadow = _SHADOW[condition]
    if shadow:
        dark = _coarse(lambda x, y: fbm(x * 0.35 + cseed % 83, y * 0.35, cseed + 3, octaves=2),
                       scene, factor=4)
        light *= np.where(mat == SKY, 1.0, 1.0 - shadow * np.clip((dark - 0.45) * 4.0, 0, 1))
    gain, tint, contrast, haze_hex, _ = _LOOK[condition]
    cg = np.float32(contrast) * gain * np.asarray(tint, np.float32)
    haze_c = np.array(_rgb(haze_hex)[0], np.float32)
    img *= light[..., None]
    img += hz[..., None] * haze_c
    img -= 0.5
    img *= cg
    img += 0.5 * gain * np.asarray(tint, np.float32)
    if condition == "night":
        img *= np.exp(-7.0 * hz - 3.0 * np.clip(0.85 - _ROWS(mat.shape[0]), 0, 1))[..., None]
        win = mat == WINDOW
        lit = (scene.obj[win] > 0.35)[:, None]
        glow = np.float32([1.0, 0.78, 0.45]) * (0.7 + 0.3 * scene.tex[win])[:, None]
        img[win] = np.where(lit, glow, img[win])


@functools.lru_cache(maxsize=1)
def _noise_bank():
    """A fixed bank of Gaussian samples (16 MiB), made when the route first renders, not
    at ``import spacp``."""
    return np.random.default_rng(20130901).standard_normal(1 << 22, dtype=np.float32)


def _nuisance(img, condition, frame, seed, traversal, misalignment):
    """Per-condition misalignment, exposure jitter and sensor noise; returns uint8.

    The sensor noise is a window of a fixed bank of Gaussian samples, at an offset drawn
    per frame and condition: as random as drawing it anew, at the cost of a slice.
    """
    rng = np.random.default_rng([seed, traversal, CONDITIONS.index(condition), frame])
    h, w = img.shape[:2]
    dx, dy = rng.uniform(-misalignment, misalignment, size=2)
    gain = rng.normal(1.0, 0.04)
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    img = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    n = img.size
    bank = _noise_bank()
    if n > bank.size:
        noise = rng.standard_normal(n, dtype=np.float32)
    else:
        start = int(rng.integers(0, bank.size - n + 1))
        noise = bank[start:start + n]
    img *= np.float32(gain * 255.0)
    img += noise.reshape(img.shape) * np.float32(_LOOK[condition][4] * 255.0) + np.float32(0.5)
    return np.clip(img, 0, 255, out=img).astype(np.uint8)


@functools.lru_cache(maxsize=4)
def _cached_scene(position, h, w, seed):
    # lets lazily rendered conditions of the same frame share its geometry
    return _render_scene(position, h, w, seed)


def _render_frames(frame, conditions, image_size, step, seed, traversal, misalignment):
    h, w = image_size
    scene = _cached_scene(frame * step, h, w, seed)
    return {
        c: _nuisance(_colour(scene, c, seed), c, frame, seed, traversal, misalignment)
        for c in conditions
    }


class _RouteLoader:
    """Renders frame ``k`` of one condition on access (picklable)."""

    def __init__(self, condition, params):
        self.condition = condition
        self.params = params

    def __call__(self, k):
        return _render_frames(k, (self.condition,), **self.params)[self.condition]


def _check_seed(random_state):
    if random_state is None:
        return int(np.random.default_rng().integers(2**31))
    if isinstance(random_state, np.random.RandomState):
        return int(random_state.randint(2**31))
    if isinstance(random_state, np.random.Generator):
        return int(random_state.integers(2**31))
    if isinstance(random_state, numbers.Integral) and random_state >= 0:
        return int(random_state)
    raise ValueError(
        f"random_state must be None, a non-negative int or a numpy random generator, got {random_state!r}"
    )


#: the longest route make_route renders (139 hours of a ride at 2 frames a second)
MAX_ROUTE_FRAMES = 1_000_000


@validate_params(
    {
        "n_frames": [IntInterval(1, MAX_ROUTE_FRAMES, closed="both")],
        "image_size": [tuple, list],
        "conditions": [str, tuple, list],
        "step": [RealInterval(0, None, closed="neither")],
        "traversal": [IntInterval(0, None, closed="left")],
        "misalignment": [RealInterval(0, None, closed="left")],
        # 2**32 - 1: the landscape's hash takes the seed modulo 2**32 (4294967296 drew
        # seed 0's places)
        "random_state": [None, IntInterval(0, 2**32 - 1, closed="both"),
                         np.random.RandomState, np.random.Generator],
        "lazy": ["boolean"],
    },
    prefer_skip_nested_validation=True,
)

def make_route(
    n_frames=200,
    image_size=(120, 214),
    conditions=("spring", "summer", "fall", "winter", "night"),
    *,
    step=0.12,
    misalignment=2.0,
    traversal=0,
    lazy=False,
    random_state=None,
):
    """Render the built-in route: pixel-aligned frames of one train ride under several conditions.

    A deterministic side-window view of a non-repeating landscape (mountains, forested
    hills, conifers and deciduous trees, lakes, fields, houses, boulders, the track
    embankment) rendered per material, so that every condition changes every material in
    its own way: grass and fields turn to snow, foliage to orange or bare branches, water
    to ice, the sky to overcast, and snow settles on the upper surfaces of roofs, rocks and
    conifers. Consecutive frames overlap (the camera moves ``step`` image heights per frame
    on the nearest ground, distant layers less: parallax). Each condition is misaligned by
    up to ``misalignment`` pixels per frame and has its own exposure jitter and sensor noise.

    Parameters
    ----------
    n_frames : int, default=200
        Frames per condition.
    image_size : (int, int), default=(120, 214)
        ``(height, width)`` of every frame; ``(480, 854)`` gives the paper's resolution.
    conditions : sequence of str, default=all of ``CONDITIONS``
        Any of ``"spring"``, ``"summer"``, ``"fall"``, ``"winter"``, ``"night"`` (a
        summer night: dark, blue, with lit windows).
    step : float, default=0.12
        Camera advance per frame, in image heights on the nearest ground.
    misalignment : float, default=2.0
        Largest per-frame shift, in pixels, of a condition against the true alignment.
    traversal : int >= 0, default=0
        Selects the nuisance (misalignment, exposure, noise) without changing the scene:
        ``traversal=1`` is a second drive along the same route in the same conditions.
    lazy : bool, default=False
        If True, frames are rendered when accessed instead of all at once (for long routes
        or large images); the pixels are the same.
    random_state : int, numpy Generator or None
        Seeds the landscape and the nuisance: an int from 0 to 2**32 - 1.

    Returns
    -------
    AlignedDataset
        One :class:`ImageSequence` of ``(H, W, 3)`` uint8 RGB frames per condition; frame
        ``i`` of every condition shows place ``i`` (``route.places == arange(n_frames)``).

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> route = make_route(n_frames=8, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> route
    AlignedDataset('route': 8 frames of 48x85 RGB, conditions ['summer', 'winter'])
    >>> summer, winter = route["summer"][0], route["winter"][0]
    >>> summer.shape, bool((summer != winter).any())
    ((48, 85, 3), True)
    """
    h, w = check_size(image_size, "image_size")
    if h < 8 or w < 8:
        raise ValueError(f"image_size must be at least (8, 8), got {(h, w)}")
    check_image_pixels(w, h, f"image_size {(h, w)}")
    if isinstance(conditions, str):
        conditions = (conditions,)
    conditions = tuple(conditions)
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown or not conditions or len(set(conditions)) != len(conditions):
        raise ValueError(
            f"conditions must be distinct names from {CONDITIONS}, got {conditions!r}"
        )
    seed = _check_seed(random_state)
    params = dict(
        image_size=(h, w), step=float(step), seed=seed, traversal=int(traversal),
        misalignment=float(misalignment),
    )
    names = [f"{i:05d}" for i in range(n_frames)]
    if lazy:
        sequences = {c: ImageSequence(_RouteLoader(c, params), names, (h, w, 3)) for c in conditions}
    else:
        frames = {c: np.empty((n_frames, h, w, 3), np.uint8) for c in conditions}
        for i in range(n_frames):
            for c, img in _render_frames(i, conditions, **params).items():
                frames[c][i] = img
        sequences = {c: ImageSequence.from_array(frames[c], names) for c in conditions}
    return AlignedDataset(sequences, np.arange(n_frames), "route")
