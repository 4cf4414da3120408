"""A hostile user's review of the recorded mass and source share (commit 1b56dc4: the
predictions folder's manifest and ``spacp evaluate --model``'s JSON) and of ``predict``
refusing aligned patches holding NaN or inf (commit c090257): each test says what went
wrong before its fix."""

from pathlib import Path

import numpy as np
import pytest

import spacp
from spacp.datasets import load_sequence

from helpers import with_params

ROOT = Path(__file__).resolve().parents[1]


def test_nan_written_in_place_after_a_prediction_is_documented(model, cli_route):
    """Before: the CHANGELOG said aligned patches holding NaN or inf "set by hand in
    memory" are refused by ``predict``, and ``predict``'s docstring that an array written
    into in place is not seen. The check runs once an array (the cache compares
    identity), so NaN written into the aligned patches in place after a prediction is
    not refused, and the aligned painting at source_share=0, which paints the aligned
    patches themselves, painted it (every pixel of the frame's prediction 0, or NaN in a
    float one). Both now say what is checked: an array assigned, once."""
    frame = load_sequence(cli_route / "spring")[0]
    acp = with_params(model, painting="aligned")
    acp.aligned_patches_ = acp.aligned_patches_.copy()  # the fixture's model untouched
    acp.extra_aligned_patches_ = [t.copy() for t in acp.extra_aligned_patches_]
    acp.predict(frame)
    for table in [acp.aligned_patches_, *acp.extra_aligned_patches_]:
        table[:] = np.nan  # in place: not checked again, as documented
    assert np.isnan(acp.predict(np.asarray(frame, np.float32) / 255)).all()
    # an array assigned is checked
    acp.aligned_patches_ = acp.aligned_patches_.copy()
    with pytest.raises(ValueError, match=r"aligned_patches_ holds NaN, inf or values outside"):
        acp.predict(frame)
    doc = " ".join(spacp.AppearanceChangePredictor.predict.__doc__.split())
    assert "written into in place after a prediction they are not checked again" in doc
    changelog = " ".join((ROOT / "CHANGELOG.md").read_text().split())
    assert "NaN written into the array in place after a prediction is not seen" in changelog


def test_the_demo_reports_a_numpy_mass_as_the_number_it_is(tmp_path):
    """Before: ``run_demo(predictor={"dictionary__mass": np.float32(0.5)})`` trained,
    predicted and matched every way, wrote ``results.json`` with the mass as the string
    ``"0.5"`` (``default=str``), then failed writing ``report.html``: "Object of type
    float32 is not JSON serializable", the class of failure 1b56dc4 fixed in the
    predictions folder's manifest. The predictor's parameters are reported as Python
    numbers now."""
    import json

    from spacp.demo import run_demo

    out = tmp_path / "demo"
    results = run_demo(out=out, n_frames=40, image_size=(48, 85), quiet=True, n_jobs=1,
                       predictor={"dictionary__mass": np.float32(0.5),
                                  "source_share": np.float64(0.25),
                                  "vocabulary__n_words": np.int64(16),
                                  "segmenter__n_segments": 60})
    assert (out / "report.html").is_file()
    recorded = json.loads((out / "results.json").read_text())["parameters"]["predictor"]
    for name, want in (("dictionary__mass", 0.5), ("source_share", 0.25),
                       ("vocabulary__n_words", 16)):
        assert recorded[name] == want and type(recorded[name]) is type(want)
        assert type(results["parameters"]["predictor"][name]) is type(want)
