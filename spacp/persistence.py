"""Saving and loading fitted models, atomically and with a version check."""

from pathlib import Path

import joblib

from ._io import atomic_path
from ._version import __version__

__all__ = ["save", "load", "IncompatibleModelError"]

_FORMAT = "spacp-model"


class IncompatibleModelError(ValueError):
    """A model file that this version of spacp cannot read.

    Examples
    --------
    >>> from spacp.persistence import IncompatibleModelError
    >>> issubclass(IncompatibleModelError, ValueError)
    True
    """


def _major_minor(version):
    parts = str(version).split(".")
    return tuple(parts[:2])


def save(model, path, compress=0):
    """Save a fitted spacp model (or any estimator) to ``path``, atomically.

    The file records the spacp version; :func:`load` refuses files of another major.minor
    version. A reader never sees a half-written file (a temporary file is renamed).

    Parameters
    ----------
    model : object
    path : str or path
    compress : int, default=0
        joblib compression level (0 to 9).

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, os
    >>> import spacp
    >>> path = os.path.join(tempfile.mkdtemp(), "model.spacp")
    >>> _ = spacp.save(spacp.SuperpixelSegmenter(n_segments=50), path)
    >>> spacp.load(path).n_segments
    50
    """
    path = Path(path)
    payload = {"format": _FORMAT, "spacp_version": __version__, "model": model}
    with atomic_path(path) as tmp:
        joblib.dump(payload, tmp, compress=compress)
    return path


def load(path):
    """Load a model saved by :func:`save`.

    Parameters
    ----------
    path : str or path

    Returns
    -------
    object

    Raises
    ------
    IncompatibleModelError
        If the file is not a spacp model, or was written by an incompatible spacp version.

    Examples
    --------
    >>> import tempfile, os
    >>> import spacp
    >>> path = os.path.join(tempfile.mkdtemp(), "model.spacp")
    >>> _ = spacp.save(spacp.TranslationDictionary(mass=0.5), path)
    >>> spacp.load(path).mass
    0.5
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        payload = joblib.load(path)
    except Exception as exc:
        raise IncompatibleModelError(f"{path} is not a readable spacp model file: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise IncompatibleModelError(f"{path} is not a spacp model file (use joblib.load for plain pickles)")
    version = payload.get("spacp_version")
    if _major_minor(version) != _major_minor(__version__):
        raise IncompatibleModelError(
            f"{path} was written by spacp {version}; this is spacp {__version__}, which reads "
            f"models of version {'.'.join(_major_minor(__version__))}.x only: refit the model "
            f"or install spacp {version}"
        )
    return payload["model"]
