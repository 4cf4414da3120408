"""A hostile user's review of ``AppearanceChangePredictor(still_threshold=t)`` (commit
830db6e: the still training pairs left out of ``fit``, ``still_pairs_`` in the model
file, ``--still-threshold`` on ``spacp fit``, ``demo`` and ``experiment``): each test says
what went wrong before its fix."""

from pathlib import Path

import numpy as np
import pytest

from spacp import AppearanceChangePredictor
from spacp.datasets import make_route

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(40, 72), conditions=("summer", "winter"),
                      random_state=3)


def _acp(**params):
    return AppearanceChangePredictor(random_state=0, n_jobs=1, **params).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16)


def test_an_experiments_report_names_the_still_threshold(route):
    """Before: ``predictor_info`` (the ``predictor`` of every experiment's ``info`` and of
    the demo's results.json) kept ``painting``, ``dither``, ``n_vocabularies`` and
    ``source_share`` but left ``still_threshold`` out (it keeps other parameters only when
    nested, ``a__b``; the class of failure test_hostile29 fixed for the share): ``spacp
    demo --still-threshold 2`` and ``spacp experiment --still-threshold 2`` wrote reports
    that could not be told from a fit on every pair, though docs/cli.md says results.json
    lists "every one the dict set away from its default"."""
    from spacp.experiments import ExperimentRun
    from spacp.experiments._protocol import predictor_info

    assert predictor_info(_acp(still_threshold=2.0))["still_threshold"] == 2.0
    assert predictor_info(_acp())["still_threshold"] is None
    # a numpy threshold as the Python number it is (the demo writes it as JSON)
    got = predictor_info(_acp(still_threshold=np.float32(2)))["still_threshold"]
    assert got == 2.0 and type(got) is float
    run = ExperimentRun(route, "summer", "winter", 4, 0, {"still_threshold": 3.0})
    assert run.info()["predictor"]["still_threshold"] == 3.0
