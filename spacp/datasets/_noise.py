"""Deterministic, non-periodic procedural noise (value noise on a hashed lattice).

Every function here is a pure function of its coordinates and an integer seed, so any
part of an arbitrarily long route can be rendered on its own, in any order, and gives
the same pixels. No table is involved, hence no period: the route never repeats.
"""

import numpy as np

_MASK = 0xFFFFFFFF
_M1, _M2, _M3 = 0x8DA6B343, 0xD8163841, 0xCB1AB31F
_F1, _F2 = np.uint32(0x85EBCA6B), np.uint32(0xC2B2AE35)
_S16, _S13 = np.uint32(16), np.uint32(13)
_TO01 = np.float32(1.0 / (1 << 24))


def _lattice(i, multiplier):
    """``i * multiplier`` modulo 2**32, as uint32 (i: integer-valued array)."""
    with np.errstate(over="ignore"):
        return (np.asarray(i, dtype=np.int64) & _MASK).astype(np.uint32) * np.uint32(multiplier)


def _finish(h):
    with np.errstate(over="ignore"):
        h = h ^ (h >> _S16)
        h *= _F1
        h ^= h >> _S13
        h *= _F2
        h ^= h >> _S16
    return (h >> np.uint32(8)).astype(np.float32) * _TO01


def _seed_term(seed):
    return np.uint32((int(seed) * _M3) & _MASK)


def hash01(ix, iy, seed):
    """Hash integer lattice coordinates (broadcast together) to floats uniform in [0, 1).

    Examples
    --------
    >>> from spacp.datasets._noise import hash01
    >>> v = hash01([0, 1, 2], 5, seed=3)
    >>> v.shape, bool(((v >= 0) & (v < 1)).all())
    ((3,), True)
    """
    return _finish(_lattice(ix, _M1) ^ _lattice(iy, _M2) ^ _seed_term(seed))


def value_noise(x, y, seed):
    """Smooth value noise in [0, 1) with unit lattice spacing."""
    x = np.asarray(x, dtype=np.float32)
    y = np.asarray(y, dtype=np.float32)
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    fx *= fx * (3.0 - 2.0 * fx)
    fy *= fy * (3.0 - 2.0 * fy)
    hx0 = _lattice(x0, _M1)
    with np.errstate(over="ignore"):
        hx1 = hx0 + np.uint32(_M1)
        hy = _lattice(y0, _M2)
        hy1 = (hy + np.uint32(_M2)) ^ _seed_term(seed)
    hy0 = hy ^ _seed_term(seed)
    v00 = _finish(hx0 ^ hy0)
    v10 = _finish(hx1 ^ hy0)
    v01 = _finish(hx0 ^ hy1)
    v11 = _finish(hx1 ^ hy1)
    top = v00 + (v10 - v00) * fx
    bottom = v01 + (v11 - v01) * fx
    return top + (bottom - top) * fy


def fbm(x, y, seed, octaves=3, gain=0.5):
    """Fractal sum of ``octaves`` value-noise layers, rescaled to [0, 1]."""
    x = np.asarray(x, dtype=np.float32)
    y = np.asarray(y, dtype=np.float32)
    total = np.zeros(np.broadcast_shapes(x.shape, y.shape), dtype=np.float32)
    amplitude = 1.0
    norm = 0.0
    frequency = np.float32(1.0)
    for octave in range(octaves):
        total += np.float32(amplitude) * value_noise(x * frequency, y * frequency, seed * 7919 + octave)
        norm += amplitude
        amplitude *= gain
        frequency *= np.float32(2.0)
    return total / np.float32(norm)
