"""spacp: superpixel-based appearance change prediction for place recognition across seasons.

The estimators of SP-ACP, chained inside :class:`AppearanceChangePredictor`, and the
types that flow between them:

- :class:`SuperpixelSegmenter` (images to :class:`Segmentation`)
- :class:`SuperpixelDescriptor` (segmentations to descriptor arrays, bundled with their
  segmentation as :class:`SuperpixelFeatures`)
- :class:`HierarchicalVocabulary` (features to :class:`WordMap`, with word patches)
- :class:`TranslationDictionary` (source word maps and target word maps to translations)

:func:`save` and :func:`load` keep fitted models in a file of data only (never code:
docs/model-format.md); :class:`ModelFileError` is what a damaged or tampered file raises.

Data: :mod:`spacp.datasets`.
"""

import importlib

from ._version import __version__

# The public names are imported when first used (PEP 562), so that ``import spacp`` costs
# what Python's own import costs (scikit-learn alone takes most of a second to import) and
# renders and allocates nothing; ``from spacp import X`` and ``spacp.X`` work as usual.
_EXPORTS = {
    "AppearanceChangePredictor": ".predictor",
    "HierarchicalVocabulary": ".vocabulary",
    "ModelFileError": ".persistence",
    "Segmentation": ".types",
    "SuperpixelDescriptor": ".descriptors",
    "SuperpixelFeatures": ".types",
    "SuperpixelSegmenter": ".segmentation",
    "TranslationDictionary": ".dictionary",
    "WordMap": ".types",
    "load": ".persistence",
    "save": ".persistence",
}
_SUBMODULES = ("cli", "datasets", "demo", "descriptors", "dictionary", "experiments",
               "metrics", "persistence", "place_recognition", "plotting", "predictor",
               "segmentation", "synthesis", "types", "vocabulary")

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module("." + name, __name__)
    else:
        raise AttributeError(f"module 'spacp' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))
