"""Helpers shared by the tests (importable; fixtures stay in conftest.py)."""

import numpy as np
from sklearn.base import clone


def frozen(array):
    """A read-only copy, so that a test fails if the code writes into its input."""
    array = np.array(array)
    array.flags.writeable = False
    return array


def with_params(model, **params):
    """A clone of the fitted ``model`` with ``params`` set, sharing its fitted state (the
    attributes ending in an underscore), so that a prediction-time parameter can be
    changed without fitting again or touching ``model``."""
    other = clone(model).set_params(**params)
    other.__dict__.update({k: v for k, v in model.__dict__.items() if k.endswith("_")})
    return other
