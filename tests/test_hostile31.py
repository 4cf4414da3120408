"""A hostile user's review of ``AppearanceChangePredictor(painting="calibrated")`` (commit
c584137): each test says what went wrong before its fix."""

import re
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import AppearanceChangePredictor
from spacp.datasets import make_route

from helpers import with_params


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


@pytest.fixture(scope="module", params=[1, 2])
def fitted(route, request):
    return AppearanceChangePredictor(random_state=0, n_jobs=1,
                                     n_vocabularies=request.param).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8).fit(
        list(route["summer"]), list(route["winter"]))


@pytest.mark.parametrize("kind", ["float32", "uint16"])
@pytest.mark.parametrize("share", [0.0, 0.3])
def test_at_mass_one_float_and_uint16_predictions_are_the_aligned_ones_bit_for_bit(
        route, fitted, kind, share):
    """Before: the docs' and the docstring's "at mass 1.0 the aligned painting bit for
    bit" held for uint8 predictions only. The table was ``a * (m + e) / (f + e)``, which
    rounds ``a * (m + e)`` before dividing by the same ``f + e`` and lands an ulp off
    ``a`` in about one value in thirteen: float predictions differed from the aligned
    painting's by up to 1.2e-7 in hundreds of pixels an image, and uint16 ones by a
    level. The ratio is taken first now: exactly 1 at mass 1.0."""
    images = [np.asarray(x, np.float32) / 255 for x in route["summer"][:3]]
    if kind == "uint16":
        images = [np.round(x * 65535).astype(np.uint16) for x in images]
    aligned = with_params(fitted, painting="aligned", source_share=share).predict(images)
    for mass in (1.0, 1):
        calibrated = with_params(fitted, painting="calibrated", dictionary__mass=mass,
                           source_share=share).predict(images)
        for a, c in zip(aligned, calibrated):
            assert c.dtype == a.dtype == images[0].dtype
            np.testing.assert_array_equal(c, a)
    # the tables themselves: the aligned patches, exactly
    _, tables = with_params(fitted, painting="calibrated", dictionary__mass=1.0)._painting_tables()
    for table, want in zip(tables, [fitted.aligned_patches_, *fitted.extra_aligned_patches_]):
        np.testing.assert_array_equal(table, want)


_ROOT = Path(__file__).resolve().parents[1]


def _sections(page):
    """What a reference may name on ``page``: its headings and the openings of its bold
    paragraph titles (``**The default takes three members.**``), whitespace folded."""
    text = page.read_text()
    found = [m.group(1) for m in re.finditer(r"^#+\s*(.+)$", text, re.M)]
    found += [m.group(1) for m in re.finditer(r"\*\*([^*]+)\*\*", text)]
    return [" ".join(s.split()).strip("`").lower() for s in found]


def test_every_docs_section_a_page_cites_exists():
    """Before: docs/sp_acp.md's "Calibrated painting" sent the reader twice to
    docs/experiments.md ("The calibrated painting") for its measurements (the additive
    form's tunnel frames, how the painting compares with the others), a section that page
    does not have. Every ``docs/PAGE.md, "Title"`` and ``docs/PAGE.md ("Title")`` of the
    docs, the README and the changelog names a heading or a bold title of that page."""
    pages = sorted((_ROOT / "docs").glob("*.md")) + [_ROOT / "README.md",
                                                     _ROOT / "CHANGELOG.md"]
    missing = []
    for page in pages:
        text = page.read_text()
        for m in re.finditer(r"docs/([\w-]+\.md)(?:,\s*|\s*\()\"([^\"]+)\"", text):
            target = _ROOT / "docs" / m.group(1)
            title = " ".join(m.group(2).split()).lower()
            if target.exists() and not any(s.startswith(title) for s in _sections(target)):
                missing.append(f"{page.name} cites {m.group(1)} {m.group(2)!r}")
    assert not missing, missing


@pytest.mark.parametrize("flag", [True, np.True_])
def test_a_bool_mass_is_refused(route, fitted, flag, tmp_path):
    """Before: ``dictionary__mass=True`` (as a switch, "use the mass") was the number 1:
    the calibrated painting silently painted the aligned patches (the translation the
    full mix), ``fit`` and ``save`` took it and wrote ``"mass": true`` into the model file,
    ``load`` read it back. A bool is refused now, as ``source_share=True`` is, by
    ``predict``, ``fit``, ``save`` and ``load``; the numbers 1 and 1.0 still pass."""
    from test_model_format import tampered

    S, W = list(route["summer"]), list(route["winter"])
    for painting in ("calibrated", "translation"):
        acp = with_params(fitted, painting=painting, dictionary__mass=flag)
        with pytest.raises(ValueError, match="mass must be a float in \\(0, 1\\] or 'wta', "
                                             "got (np.)?True"):
            acp.predict(S[0])
        assert acp.get_params()["dictionary__mass"] is flag  # the user's value, untouched
    with pytest.raises(InvalidParameterError, match="'mass' parameter.*Got (np.)?True"):
        clone(acp).fit(S, W)
    with pytest.raises(ValueError, match="'mass' parameter.*Nothing was written"):
        spacp.save(acp, tmp_path / "flag.spacp")
    assert not (tmp_path / "flag.spacp").exists()
    path = spacp.save(with_params(fitted, dictionary__mass=1.0), tmp_path / "m.spacp")

    def edit(manifest, arrays):
        manifest["model"]["params"]["dictionary"]["estimator"]["params"]["mass"] = True

    with pytest.raises(spacp.ModelFileError, match="'mass' parameter"):
        spacp.load(tampered(path, tmp_path / "edited.spacp", edit))
    for number in (1, 1.0, np.int64(1), np.float32(0.5), "wta"):
        with_params(fitted, painting="calibrated", dictionary__mass=number).predict(S[0])
