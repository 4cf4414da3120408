"""Superpixel descriptors: Lab colour histogram, upright SURF (or SIFT), vertical position.

The default layout is the paper's Table II (reference decision 4), 159 dimensions:
``[Lab histogram 3 x 10 | U-SURF 128 | y / H]``:

- **colour**: for each of L, a and b a 10-bin histogram of the superpixel's pixels with
  fixed edges over the full range (L in [0, 100], a and b in [-128, 128]), each channel's
  histogram summing to 1;
- **texture**: the 128-dim extended upright SURF descriptor over the whole superpixel, the
  keypoint at its centroid, scale ``s = max(bbox width, bbox height) / 20`` (see
  ``spacp._usurf`` for the exact definition), computed on the grey image;
- **y**: the row of the centroid divided by the image height.

``weights`` scales the three blocks. The defaults (1.0, 1.5, 4.0) were measured, not
guessed: on the real 854x480 Nordland frames (10 frames, both seasons, 1,000 superpixels,
20,000 random pairs of superpixels) the unweighted blocks contribute mean squared distances
of 2.76 (colour), 1.26 (U-SURF) and 0.16 (y); the weights equalise these to about 2.7 each,
so that no block drowns the others in the vocabulary's k-means (docs/superpixels.md).
"""


import cv2
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils._param_validation import StrOptions

from ._histogram import histogram_counts
from ._parallel import parallel_map
from ._pixels import grey255, prepare
from ._usurf import usurf
from ._validation import (
    MAX_COLOR_BINS,
    N_JOBS_CONSTRAINT,
    IntInterval,
    check_descriptor_params,
    check_segmentation,
    is_list_like,
)
from .types import Segmentation

__all__ = ["SuperpixelDescriptor", "describe"]

_LAB_RANGES = ((0.0, 100.0), (-128.0, 128.0), (-128.0, 128.0))


def lab_histograms(lab, labels, n_segments, bins=10):
    """(n_segments, 3 * bins) per-channel Lab histograms, each channel summing to 1.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.descriptors import lab_histograms
    >>> lab = np.zeros((2, 2, 3), np.float32); lab[..., 0] = [[5, 95], [5, 95]]
    >>> h = lab_histograms(lab, np.array([[0, 1], [0, 1]]), 2, bins=10)
    >>> h[0, :10].tolist() == [1.0] + [0.0] * 9, float(h[1, 9])
    (True, 1.0)
    """
    lab = np.ascontiguousarray(lab, dtype=np.float32)
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    los = np.array([r[0] for r in _LAB_RANGES])
    widths = np.array([r[1] - r[0] for r in _LAB_RANGES])
    counts = np.zeros((n_segments, 3 * bins), np.int64)
    histogram_counts(lab, labels, los, bins / widths, bins, counts)
    area = counts[:, :bins].sum(axis=1, keepdims=True)
    return (counts / area).astype(np.float32)


def surf_scale(segmentation):
    """U-SURF scale of every superpixel: ``max(bbox width, bbox height) / 20``."""
    b = segmentation.bbox
    return np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]).astype(np.float64) / 20.0


def _sift(grey255, segmentation):
    grey = np.clip(grey255 + 0.5, 0, 255).astype(np.uint8)
    b = segmentation.bbox
    # OpenCV's SIFT window is about 6 x size wide: cover the larger bbox side
    size = np.maximum(np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]) / 6.0, 1.0)
    cy, cx = segmentation.centroid[:, 0], segmentation.centroid[:, 1]
    kps = [cv2.KeyPoint(float(x), float(y), float(s), 0.0) for y, x, s in zip(cy, cx, size)]
    sift = cv2.SIFT_create()
    kps_out, desc = sift.compute(grey, kps)
    if desc is None or len(kps_out) != len(kps):
        raise RuntimeError(
            f"OpenCV's SIFT returned {0 if desc is None else len(desc)} descriptors for "
            f"{len(kps)} superpixels"
        )
    desc = desc.astype(np.float64)
    norm = np.linalg.norm(desc, axis=1, keepdims=True)
    return (desc / np.maximum(norm, np.finfo(np.float32).eps)).astype(np.float32)


def describe(segmentation, color_bins=10, texture="usurf", include_y=True, weights=(1.0, 1.5, 4.0)):
    """The descriptor of every superpixel of one segmentation.

    Parameters
    ----------
    segmentation : Segmentation
    color_bins : int or None, default=10
        Bins per Lab channel, at most 256; None or 0 switches the colour block off.
    texture : {"usurf", "sift"} or None, default="usurf"
    include_y : bool, default=True
    weights : (float, float, float), default=(1.0, 1.5, 4.0)
        Factors of the colour, texture and y blocks, each from 0 to 1e6.

    Returns
    -------
    ndarray of float32, shape (n_segments, d)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.segmentation import segment
    >>> from spacp.descriptors import describe
    >>> rng = np.random.default_rng(1)
    >>> seg = segment(rng.random((40, 60, 3)), n_segments=12)
    >>> describe(seg).shape == (seg.n_segments, 159)
    True
    """
    weights = check_descriptor_params(color_bins, texture, include_y, weights)
    return _describe_checked(segmentation, check_segmentation(segmentation), color_bins,
                             texture, include_y, weights)


def _describe_checked(segmentation, image, color_bins, texture, include_y, weights):
    return _describe_pixels(segmentation, prepare(image), color_bins, texture, include_y,
                            weights)


def describe_prepared(descriptor, segmentation, pixels):
    """Package-internal: the descriptors of one segmentation whose image is already
    converted (:class:`spacp._pixels.Pixels`, the float RGB and Lab the segmenter used),
    with the parameters of ``descriptor``. A descriptor of another kind (or one whose
    ``transform`` is overridden) is asked through its own ``transform(segmentation)``,
    which must return one row per superpixel."""
    if type(descriptor).transform is not SuperpixelDescriptor.transform:
        D = np.asarray(descriptor.transform(segmentation))
        if D.ndim != 2 or len(D) != segmentation.n_segments:
            raise ValueError(f"{type(descriptor).__name__}.transform(segmentation) must return "
                             f"one row per superpixel ({segmentation.n_segments}), got shape "
                             f"{D.shape}")
        return D
    return _describe_pixels(segmentation, pixels, descriptor.color_bins, descriptor.texture,
                            descriptor.include_y, descriptor._check())


def _describe_pixels(segmentation, pixels, color_bins, texture, include_y, weights):
    blocks = []
    if color_bins:
        hist = lab_histograms(pixels.lab, segmentation.labels, segmentation.n_segments, color_bins)
        blocks.append(hist * np.float32(weights[0]))
    if texture is not None:
        grey = grey255(pixels.rgb)
        if texture == "usurf":
            cy, cx = segmentation.centroid[:, 0] + 0.5, segmentation.centroid[:, 1] + 0.5
            tex = usurf(grey, cy, cx, np.maximum(surf_scale(segmentation), 0.05))
        elif texture == "sift":
            tex = _sift(grey, segmentation)
        else:
            raise ValueError(f"texture must be 'usurf', 'sift' or None, got {texture!r}")
        blocks.append(tex * np.float32(weights[1]))
    if include_y:
        y = (segmentation.centroid[:, :1] + 0.5) / segmentation.shape[0]
        blocks.append((y * weights[2]).astype(np.float32))
    if not blocks:
        raise ValueError("every descriptor block is switched off: nothing to describe")
    return np.concatenate(blocks, axis=1)


class SuperpixelDescriptor(TransformerMixin, BaseEstimator, auto_wrap_output_keys=None):
    """Describe every superpixel of every segmentation (a scikit-learn transformer).

    ``transform(segmentations)`` gives, for each :class:`~spacp.Segmentation`, an
    ``(n_segments, d)`` float32 array; by default the paper's 159 dimensions
    ``[Lab histogram 3 x 10 | U-SURF 128 | y / H]``. It is stateless.

    Parameters
    ----------
    color_bins : int or None, default=10
        Bins per Lab channel, at most 256 (fixed edges: L in [0, 100], a and b in
        [-128, 128]); each channel's histogram sums to 1. None or 0 switches the block off.
    texture : {"usurf", "sift"} or None, default="usurf"
        "usurf": 128-dim extended upright SURF over the whole superpixel, keypoint at the
        centroid, scale max(bbox side) / 20 (spacp's own, vectorised: OpenCV's wheels lack
        SURF). "sift": OpenCV's SIFT, upright, at the centroid, size from the bounding box.
    include_y : bool, default=True
        Append the centroid's row divided by the image height.
    weights : tuple of 3 floats, default=(1.0, 1.5, 4.0)
        Factors of the colour, texture and y blocks, each from 0 to 1e6 (only their ratios
        matter); the default gives the three blocks
        equal mean squared distances on real frames (see the module documentation).
    n_jobs : int or None, default=None
        Segmentations described in parallel through joblib.

    Notes
    -----
    ``transform`` gives one array per segmentation (superpixels of every image are rows of
    their own image's array), not one table, so scikit-learn's pandas and polars output
    (``config_context(transform_output=...)``) do not wrap it, and it has no
    ``set_output``, as no spacp stage has: the descriptors come as arrays whatever that
    setting. ``get_feature_names_out`` names the columns of every array.

    Examples
    --------
    >>> from spacp import SuperpixelDescriptor, SuperpixelSegmenter
    >>> from spacp.datasets import make_route
    >>> frames = make_route(n_frames=2, image_size=(60, 107), random_state=0)["winter"]
    >>> segs = SuperpixelSegmenter(n_segments=80).transform(frames)
    >>> X = SuperpixelDescriptor().fit_transform(segs)
    >>> X[0].shape[1], X[0].dtype
    (159, dtype('float32'))
    >>> SuperpixelDescriptor().get_feature_names_out()[[0, 30, 158]].tolist()
    ['L0', 'usurf0', 'y']
    """

    _spacp_state = {}  # no fitted state: the parameters are the model

    _parameter_constraints = {
        "color_bins": [IntInterval(0, MAX_COLOR_BINS, closed="both"), None],
        "texture": [StrOptions({"usurf", "sift"}), None],
        "include_y": ["boolean"],
        "weights": [tuple, list, np.ndarray],
        "n_jobs": N_JOBS_CONSTRAINT,
    }

    def __init__(self, color_bins=10, texture="usurf", include_y=True, weights=(1.0, 1.5, 4.0),
                 n_jobs=None):
        self.color_bins = color_bins
        self.texture = texture
        self.include_y = include_y
        self.weights = weights
        self.n_jobs = n_jobs

    def _check(self):
        self._validate_params()
        return check_descriptor_params(self.color_bins, self.texture, self.include_y,
                                       self.weights)

    def fit(self, X=None, y=None):
        """Validate the parameters (nothing is learned); returns self.

        Parameters
        ----------
        X, y : ignored

        Returns
        -------
        self

        Examples
        --------
        >>> from spacp import SuperpixelDescriptor
        >>> SuperpixelDescriptor(texture=None).fit().texture is None
        True
        """
        self._check()
        return self

    def transform(self, X):
        """Describe the superpixels of every segmentation.

        Parameters
        ----------
        X : Segmentation or list of Segmentation

        Returns
        -------
        ndarray or list of ndarray of float32, shape (n_segments, d)
            One array per segmentation; a single array for a single segmentation.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import SuperpixelDescriptor, SuperpixelSegmenter
        >>> seg = SuperpixelSegmenter(n_segments=10).transform(np.zeros((30, 40, 3)))
        >>> SuperpixelDescriptor(texture=None, include_y=False).transform(seg).shape[1]
        30
        """
        weights = self._check()
        single = isinstance(X, Segmentation)
        if not single and not is_list_like(X):
            raise ValueError(f"X is a {type(X).__name__}; expected a Segmentation or a list of "
                             "them (the output of SuperpixelSegmenter.transform)")
        segs = [X] if single else list(X)
        if not segs:
            raise ValueError("X is empty: at least one segmentation is needed")
        for i, s in enumerate(segs):
            if not isinstance(s, Segmentation):
                raise ValueError(
                    f"X[{i}] is a {type(s).__name__}, not a Segmentation: pass the output of "
                    "SuperpixelSegmenter.transform"
                )
        images = [check_segmentation(s, None if single else i) for i, s in enumerate(segs)]
        args = (self.color_bins, self.texture, self.include_y, weights)
        out = parallel_map(_describe_checked, ((s, im) + args for s, im in zip(segs, images)),
                           self.n_jobs)
        return out[0] if single else out

    def get_feature_names_out(self, input_features=None):
        """Names of the descriptor columns.

        Parameters
        ----------
        input_features : ignored

        Returns
        -------
        ndarray of str
            ``L0..L9, a0..a9, b0..b9`` (colour), ``usurf0..usurf127`` or ``sift0..sift127``
            (texture) and ``y``, for the blocks that are switched on.

        Examples
        --------
        >>> from spacp import SuperpixelDescriptor
        >>> len(SuperpixelDescriptor(color_bins=4, texture=None).get_feature_names_out())
        13
        """
        names = []
        if self.color_bins:
            names += [f"{c}{i}" for c in "Lab" for i in range(self.color_bins)]
        if self.texture is not None:
            names += [f"{self.texture}{i}" for i in range(128)]
        if self.include_y:
            names.append("y")
        return np.asarray(names, dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.requires_fit = False
        tags.input_tags.two_d_array = False
        return tags
