"""A hostile user's review of ``AppearanceChangePredictor(still_threshold=t)`` (commit
830db6e: the still training pairs left out of ``fit``, ``still_pairs_`` in the model
file, ``--still-threshold`` on ``spacp fit``, ``demo`` and ``experiment``): each test says
what went wrong before its fix."""

import numpy as np
import pytest

from spacp import AppearanceChangePredictor
from spacp.datasets import make_route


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


@pytest.mark.parametrize("command", [["fit", "--source", "a", "--target", "b", "-o", "m"],
                                     ["demo"]])
def test_a_negative_zero_threshold_reads_as_zero(command):
    """Before: ``--still-threshold -0`` was taken as ``-0.0`` (``float("-0")``), which the
    model file's manifest, ``spacp info`` and the demo's results.json then recorded as
    ``-0.0``; ``--mass`` and ``--source-share`` read ``-0`` as 0 ("what is recorded reads
    as the number it is")."""
    import math

    from spacp.cli import _predictor_params, build_parser

    value = _predictor_params(build_parser().parse_args(
        command + ["--still-threshold", "-0"]))["still_threshold"]
    assert value == 0.0 and math.copysign(1.0, value) == 1.0


@pytest.mark.parametrize("param", ["still_threshold", "source_share"])
def test_a_fraction_is_refused_naming_the_parameter(route, param):
    """Before: ``still_threshold=fractions.Fraction(2)`` (a ``numbers.Real``) failed
    ``fit`` with scikit-learn's ``TypeError: ufunc 'isnan' not supported for the input
    types, ...`` from inside the interval check, naming no parameter (``source_share``, of
    the same constraint, too). It is refused as every other value of a wrong type is."""
    from fractions import Fraction

    from sklearn.utils._param_validation import InvalidParameterError

    S, W = list(route["summer"])[:2], list(route["winter"])[:2]
    with pytest.raises(InvalidParameterError, match=param):
        _acp(**{param: Fraction(1, 2)}).fit(S, W)
