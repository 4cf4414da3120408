"""Helpers shared by the tests (importable; fixtures stay in conftest.py)."""

import numpy as np
from sklearn.base import clone


def shared_data_dir():
    """The folder of real data sets (``$SPACP_DATA``, else ``shared/data`` beside the
    repository), or None: what the ``shared_data`` fixture skips without."""
    import os
    from pathlib import Path

    env = os.environ.get("SPACP_DATA")
    for candidate in (env, Path(__file__).resolve().parents[2] / "shared" / "data"):
        if candidate and Path(candidate).is_dir():
            return Path(candidate)
    return None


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


def load_benchmark(name):
    """The script ``benchmarks/<name>.py`` as a fresh module (the benchmarks are scripts,
    not a package), so that a test can call its functions; loaded with its folder first on
    ``sys.path``, as a script is run, so that it imports its siblings."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_test_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def write_frames(root, route, conditions=("summer", "winter")):
    """The route's frames as the shared data holds them: ``root/<condition>/00000.png``,
    ... (what a benchmark's ``--data`` names); returns ``root``."""
    from spacp._io import write_image

    for condition in conditions:
        (root / condition).mkdir()
        for i, image in enumerate(route[condition]):
            write_image(root / condition / f"{i:05d}.png", image)
    return root
