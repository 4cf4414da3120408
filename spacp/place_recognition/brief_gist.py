"""BRIEF-Gist (Sünderhauf and Protzel 2011), on the opponent colour space as in the paper.

Reference section 2 and decision 2: the image resized to ``size`` x ``size`` (area
interpolation), the uint8-safe opponent channels of OpenCV 2.4
(``O1 = sat((255 + G - R) / 2)``, ``O2 = sat((510 + R + G - 2 B) / 4)``,
``O3 = sat((R + G + B) / 3)``), one OpenCV BRIEF descriptor of ``bytes_per_channel`` bytes
per channel with the keypoint at the centre, concatenated (96 bytes by default); the
distance is the Hamming distance and the similarity its negative. ``n_tiles > 1`` splits the
image into n x n tiles with one descriptor each (the original paper's tiled variant).
"""


import cv2
import numpy as np
from sklearn.utils._param_validation import StrOptions

from .._pixels import to_uint8
from .._validation import IntInterval
from .base import PlaceMatcher

__all__ = ["BriefGist", "hamming_distances", "opponent_channels"]

_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)


def opponent_channels(rgb):
    """The three uint8 opponent channels of a uint8 RGB image (OpenCV 2.4's mapping).

    Parameters
    ----------
    rgb : ndarray of uint8, shape (H, W, 3)

    Returns
    -------
    tuple of 3 ndarrays of uint8, shape (H, W)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition.brief_gist import opponent_channels
    >>> o = opponent_channels(np.array([[[255, 0, 0]]], np.uint8))
    >>> [int(c[0, 0]) for c in o]
    [0, 191, 85]
    """
    r, g, b = (rgb[..., c].astype(np.float64) for c in range(3))
    sat = lambda x: np.clip(np.rint(x), 0, 255).astype(np.uint8)
    return sat(0.5 * (255 + g - r)), sat(0.25 * (510 + r + g - 2 * b)), sat((r + g + b) / 3.0)


def hamming_distances(A, B, chunk=1024):
    """All Hamming distances between the rows of two uint8 bit-string arrays.

    Parameters
    ----------
    A : ndarray of uint8, shape (n, bytes)
    B : ndarray of uint8, shape (m, bytes)
    chunk : int, default=1024
        Rows of ``A`` compared at once (bounds the memory of the bit counts).

    Returns
    -------
    ndarray of int32, shape (n, m)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition.brief_gist import hamming_distances
    >>> hamming_distances(np.array([[0, 255]], np.uint8), np.array([[1, 255], [0, 0]], np.uint8))
    array([[1, 8]], dtype=int32)
    """
    A = np.ascontiguousarray(A, dtype=np.uint8)
    B = np.ascontiguousarray(B, dtype=np.uint8)
    if A.shape[1] != B.shape[1]:
        raise ValueError(f"bit strings of {A.shape[1]} and {B.shape[1]} bytes")
    out = np.empty((len(A), len(B)), np.int32)
    wide = A.shape[1] % 8 == 0 and hasattr(np, "bitwise_count")
    a = A.view(np.uint64) if wide else A
    b = B.view(np.uint64) if wide else B
    for s in range(0, len(A), chunk):
        x = a[s:s + chunk, None, :] ^ b[None, :, :]
        counts = np.bitwise_count(x) if wide else _POPCOUNT[x]
        out[s:s + chunk] = counts.sum(axis=2, dtype=np.int32)
    return out


class BriefGist(PlaceMatcher):
    """Holistic BRIEF descriptors (BRIEF-Gist), matched by Hamming distance.

    Parameters
    ----------
    size : int, default=60
        Side of the square the image (or every tile) is resized to; at least 57, since
        OpenCV's BRIEF silently drops keypoints within 28 pixels of the border, and at
        most 2048.
    bytes_per_channel : {16, 32, 64}, default=32
    color : {"opponent", "grey"}, default="opponent"
        Three opponent channels (the paper's 96 bytes) or the grey image alone.
    n_tiles : int, default=1
        Tiles per side; at most the image's height and width in pixels.

    Notes
    -----
    ``decision_function`` is minus the Hamming distance (higher = more similar).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import BriefGist
    >>> rng = np.random.default_rng(0)
    >>> db = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(5)]
    >>> bg = BriefGist().fit(db)
    >>> bg.database_features_.shape
    (5, 96)
    >>> bg.predict(db).index.tolist()
    [0, 1, 2, 3, 4]
    """

    _spacp_state = PlaceMatcher._database_state("uint8")  # docs/model-format.md

    _parameter_constraints = {
        # 57: BRIEF's border; 2048: a 12 MiB image a channel, far past any use
        "size": [IntInterval(57, 2048, closed="both")],
        "bytes_per_channel": [IntInterval(16, 64, closed="both")],
        "color": [StrOptions({"opponent", "grey"})],
        "n_tiles": [IntInterval(1, None, closed="left")],
    }

    def __init__(self, size=60, bytes_per_channel=32, color="opponent", n_tiles=1):
        self.size = size
        self.bytes_per_channel = bytes_per_channel
        self.color = color
        self.n_tiles = n_tiles

    _feature_parameters = ("size", "bytes_per_channel", "color", "n_tiles")

    def _feature_columns(self):
        channels = 3 if self.color == "opponent" else 1
        return int(self.n_tiles) ** 2 * channels * int(self.bytes_per_channel)

    def _features(self, images):
        n_bytes = int(self.bytes_per_channel)
        if n_bytes not in (16, 32, 64):
            raise ValueError(f"bytes_per_channel must be 16, 32 or 64, got {self.bytes_per_channel!r}")
        brief = cv2.xfeatures2d.BriefDescriptorExtractor_create(n_bytes, False)
        centre = (self.size - 1) / 2.0
        out = []
        for i, image in enumerate(images):
            if min(image.shape[:2]) < self.n_tiles:
                raise ValueError(f"n_tiles={self.n_tiles} tiles a side, but image {i} is "
                                 f"{image.shape[1]}x{image.shape[0]} pixels: every tile needs "
                                 "at least one pixel")
            rgb = to_uint8(image)
            if rgb.ndim == 2:
                rgb = np.repeat(rgb[:, :, None], 3, axis=2)
            elif rgb.shape[2] == 1:
                rgb = np.repeat(rgb, 3, axis=2)
            parts = []
            for tile in _tiles(rgb, self.n_tiles):
                small = cv2.resize(tile, (self.size, self.size), interpolation=cv2.INTER_AREA)
                channels = opponent_channels(small) if self.color == "opponent" else (
                    cv2.cvtColor(small, cv2.COLOR_RGB2GRAY),)
                for ch in channels:
                    kps, desc = brief.compute(np.ascontiguousarray(ch), [cv2.KeyPoint(centre, centre, 1.0)])
                    if desc is None or len(kps) != 1:
                        raise RuntimeError(
                            f"OpenCV's BRIEF dropped the keypoint of image {i} (size {self.size})")
                    parts.append(desc[0])
            out.append(np.concatenate(parts))
        return np.stack(out)

    def similarity(self, query_features):
        """Minus the Hamming distances, (n_query, n_database)."""
        query_features = self._check_query_features(query_features)
        return -hamming_distances(query_features, self.database_features_).astype(np.float64)


def _tiles(image, n):
    h, w = image.shape[:2]
    rows = np.linspace(0, h, n + 1).astype(int)
    cols = np.linspace(0, w, n + 1).astype(int)
    return [image[rows[i]:rows[i + 1], cols[j]:cols[j + 1]] for i in range(n) for j in range(n)]
