"""spacp: superpixel-based appearance change prediction for place recognition across seasons.

The estimators of SP-ACP, chained inside :class:`AppearanceChangePredictor`, and the
types that flow between them:

- :class:`SuperpixelSegmenter` (images to :class:`Segmentation`)
- :class:`SuperpixelDescriptor` (segmentations to descriptor arrays, bundled with their
  segmentation as :class:`SuperpixelFeatures`)
- :class:`HierarchicalVocabulary` (features to :class:`WordMap`, with word patches)
- :class:`TranslationDictionary` (source word maps and target word maps to translations)

:func:`save` and :func:`load` keep fitted models.

Data: :mod:`spacp.datasets`.
"""

from ._version import __version__
from .descriptors import SuperpixelDescriptor
from .dictionary import TranslationDictionary
from .persistence import load, save
from .predictor import AppearanceChangePredictor
from .segmentation import Segmentation, SuperpixelSegmenter
from .vocabulary import HierarchicalVocabulary, SuperpixelFeatures, WordMap

__all__ = [
    "AppearanceChangePredictor",
    "HierarchicalVocabulary",
    "Segmentation",
    "SuperpixelDescriptor",
    "SuperpixelFeatures",
    "SuperpixelSegmenter",
    "TranslationDictionary",
    "WordMap",
    "__version__",
    "load",
    "save",
]
