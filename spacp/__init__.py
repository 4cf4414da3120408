"""spacp: superpixel-based appearance change prediction for place recognition across seasons.

The estimators of SP-ACP, chained inside a predictor (coming), and their data types:

- :class:`SuperpixelSegmenter` (images to :class:`Segmentation`)
- :class:`SuperpixelDescriptor` (segmentations to descriptor arrays)

Data: :mod:`spacp.datasets`.
"""

from ._version import __version__
from .descriptors import SuperpixelDescriptor
from .segmentation import Segmentation, SuperpixelSegmenter

__all__ = ["Segmentation", "SuperpixelDescriptor", "SuperpixelSegmenter", "__version__"]
