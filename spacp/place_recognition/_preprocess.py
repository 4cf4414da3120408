"""OpenSeqSLAM's image preprocessing, where it was first: it lives in
:mod:`spacp._preprocess` (the bottom layer, since datasets use it too)."""

from .._preprocess import patch_normalise, thumbnail, to_grey_uint8

__all__ = ["patch_normalise", "thumbnail", "to_grey_uint8"]
