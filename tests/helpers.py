"""Helpers shared by the tests (importable; fixtures stay in conftest.py)."""

import numpy as np


def frozen(array):
    """A read-only copy, so that a test fails if the code writes into its input."""
    array = np.array(array)
    array.flags.writeable = False
    return array
