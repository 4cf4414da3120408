"""The features of one image, computed or read back from the cache: what the predictor and
the streamed fit (:mod:`spacp._training`) share."""

from ._pixels import prepare
from .descriptors import describe_prepared
from .segmentation import segment_prepared
from .types import Segmentation, SuperpixelFeatures


def _described(segmenter, descriptor, image):
    """The label map and the descriptors of one checked image: what the cache keeps (the
    image itself is not pickled again inside the result). The image is converted to float
    RGB and Lab once, for the segmenter and the descriptor alike."""
    pixels = prepare(image)
    seg = segment_prepared(segmenter, pixels)
    return seg.labels, describe_prepared(descriptor, seg, pixels)


def _features(segmenter, descriptor, memory, image):
    """The :class:`SuperpixelFeatures` of one checked image, through ``memory``'s cache
    when it has a location (the geometry is recomputed from the cached labels)."""
    if getattr(memory, "location", "") is None:  # joblib.Memory(None): no cache
        pixels = prepare(image)
        seg = segment_prepared(segmenter, pixels)
        return SuperpixelFeatures(seg, describe_prepared(descriptor, seg, pixels))
    labels, descriptors = memory.cache(_described)(segmenter, descriptor, image)
    return SuperpixelFeatures(Segmentation.from_labels(image, labels), descriptors)
