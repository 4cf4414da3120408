"""spacp: superpixel-based appearance change prediction for place recognition across seasons."""

from ._version import __version__

__all__ = ["__version__"]
