"""The values that flow between the stages of SP-ACP.

:class:`Segmentation` (the superpixels of one image, with their geometry), from the segmenter
to everything after it; :class:`SuperpixelFeatures` (a segmentation with the descriptor of
every superpixel), from the descriptor to the vocabulary; :class:`WordMap` (the word of
every superpixel), from the vocabulary to the dictionary and to synthesis. Every stage
imports them from here, none from another stage. Each is frozen and holds read-only arrays.
"""

from dataclasses import dataclass

import numpy as np

from ._display import boundaries, encode_png, enlarge, word_colours
from ._pixels import to_rgb_uint8
from ._slic import label_geometry

__all__ = ["Segmentation", "SuperpixelFeatures", "WordMap"]


@dataclass(frozen=True, eq=False)
class Segmentation:
    """The superpixels of one image, with their geometry computed once.

    Attributes
    ----------
    image : ndarray
        The image that was segmented, as the caller passed it (not copied; read-only view).
    labels : ndarray of int32, shape (H, W)
        Segment of every pixel, 0..n_segments-1; every segment is 4-connected.
    n_segments : int
        The actual number of segments.
    area : ndarray of int64, shape (n_segments,)
        Pixels per segment.
    centroid : ndarray of float64, shape (n_segments, 2)
        Mean (row, column) of every segment's pixels, in pixel indices.
    bbox : ndarray of int64, shape (n_segments, 4)
        ``(row0, col0, row1, col1)`` of every segment, the end exclusive.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp import SuperpixelSegmenter
    >>> image = np.zeros((40, 60, 3), np.uint8)
    >>> image[:, 30:] = 200
    >>> seg = SuperpixelSegmenter(n_segments=6).transform(image)
    >>> seg.n_segments, seg.labels.shape, int(seg.area.sum())
    (6, (40, 60), 2400)
    >>> seg.bbox[0].tolist()
    [0, 0, 20, 30]
    """

    image: np.ndarray
    labels: np.ndarray
    n_segments: int
    area: np.ndarray
    centroid: np.ndarray
    bbox: np.ndarray

    @classmethod
    def from_labels(cls, image, labels):
        """Build a segmentation (and its geometry) from a label map with labels 0..n-1.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.types import Segmentation
        >>> labels = np.array([[0, 0, 1], [0, 1, 1]])
        >>> seg = Segmentation.from_labels(np.zeros((2, 3)), labels)
        >>> seg.area.tolist(), seg.centroid[1].tolist()
        ([3, 3], [0.6666666666666666, 1.6666666666666667])
        """
        labels = np.array(labels, dtype=np.int32, order="C")  # our own copy
        if labels.ndim != 2 or labels.size == 0 or labels.min() < 0:
            raise ValueError("labels must be a non-empty 2-D array of labels 0..n-1")
        n = int(labels.max()) + 1
        area = np.zeros(n, np.int64)
        sums = np.zeros((n, 2))
        bbox = np.empty((n, 4), np.int64)
        label_geometry(labels, area, sums, bbox)
        if (area == 0).any():
            raise ValueError("labels must be 0..n-1 with every label present")
        centroid = sums / area[:, None]
        view = image.view()
        view.flags.writeable = False
        labels.flags.writeable = False
        for a in (area, centroid, bbox):
            a.flags.writeable = False
        return cls(view, labels, n, area, centroid, bbox)

    @property
    def shape(self):
        """``(H, W)`` of the image."""
        return self.labels.shape

    def __repr__(self):
        h, w = self.labels.shape
        return f"Segmentation({self.n_segments} segments of a {h}x{w} image)"

    def _repr_png_(self):
        """The superpixel boundaries over the image, as a notebook shows it (PNG bytes)."""
        rgb, labels = enlarge(to_rgb_uint8(self.image), self.labels)
        return encode_png(boundaries(rgb, labels))


@dataclass(frozen=True, eq=False)
class SuperpixelFeatures:
    """The descriptors of the superpixels of one image, with their segmentation.

    Attributes
    ----------
    segmentation : Segmentation
    descriptors : ndarray of float32, shape (n_segments, d)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp import SuperpixelSegmenter, SuperpixelDescriptor
    >>> from spacp.types import SuperpixelFeatures
    >>> seg = SuperpixelSegmenter(n_segments=6).transform(np.zeros((20, 30, 3)))
    >>> f = SuperpixelFeatures(seg, SuperpixelDescriptor().transform(seg))
    >>> f.descriptors.shape
    (6, 159)
    """

    segmentation: Segmentation
    descriptors: np.ndarray

    def __post_init__(self):
        d = np.asarray(self.descriptors)
        if d.ndim != 2 or d.shape[0] != self.segmentation.n_segments:
            raise ValueError(
                f"descriptors of shape {d.shape} do not fit a segmentation of "
                f"{self.segmentation.n_segments} superpixels"
            )


@dataclass(frozen=True, eq=False)
class WordMap:
    """The word of every superpixel of one image.

    Attributes
    ----------
    segmentation : Segmentation
    words : ndarray of int32, shape (n_segments,)
    n_words : int
        The size of the vocabulary the words come from.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.types import Segmentation, WordMap
    >>> seg = Segmentation.from_labels(np.zeros((2, 2)), np.array([[0, 1], [0, 1]]))
    >>> WordMap(seg, np.array([3, 5]), 8).image().tolist()
    [[3, 5], [3, 5]]
    """

    segmentation: Segmentation
    words: np.ndarray
    n_words: int

    def image(self):
        """The word of every pixel, ``(H, W)``."""
        return np.asarray(self.words)[self.segmentation.labels]

    def _repr_png_(self):
        """Every superpixel in its word's colour (the same colour for a word in every
        picture), with the superpixel boundaries: PNG bytes, as a notebook shows it."""
        rgb, labels = enlarge(word_colours(self.words)[self.segmentation.labels],
                              self.segmentation.labels)
        return encode_png(boundaries(rgb, labels, colour=(40, 40, 40)))
