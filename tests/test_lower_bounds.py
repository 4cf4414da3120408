"""The dependency lower bounds are stated once, in pyproject.toml; every page that repeats
one agrees with it (docs/index.md once said scikit-learn 1.4.2 while pyproject said 1.6)."""

import re
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
# how the pages name a distribution besides its own name
ALIASES = {"opencv": "opencv-contrib-python-headless", "python": "python"}


def _bounds():
    """{distribution: lower bound} from pyproject.toml, Python's among them."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        requirements += extra
    bounds = {"python": project["requires-python"].removeprefix(">=")}
    for req in requirements:
        match = re.fullmatch(r"([A-Za-z0-9_.-]+)(\[[^]]*\])?>=([0-9.]+)(,<[0-9.]+)?",
                             req.replace(" ", ""))
        assert match, f"pyproject.toml: {req!r} has no plain '>=' lower bound"
        name = match[1].lower()
        assert bounds.get(name, match[3]) == match[3], \
            f"pyproject.toml gives {name} two lower bounds ({bounds[name]}, {match[3]})"
        bounds[name] = match[3]
    return bounds


def _release(version):
    return tuple(int(part) for part in version.split("."))


def _agrees(tested, bound):
    """A version tested at the lower bound is the bound's own release (1.6.1 for >=1.6)."""
    return _release(tested)[:len(_release(bound))] == _release(bound)


def _statements(text, bounds):
    """(distribution, version, what the page says) for every bound a page states: each
    'NAME >= X' and each 'NAME X' of a sentence listing the versions tested 'exactly'."""
    names = "|".join(sorted({re.escape(n) for n in list(bounds) + list(ALIASES)},
                            key=len, reverse=True))
    flat = " ".join(text.split())
    for match in re.finditer(rf"\b({names})(?:\s+[0-9]+\.x)?\s*\(?\s*>=\s*([0-9][0-9.]*[0-9])",
                             flat, re.I):
        yield match[1].lower(), match[2], match[0]
    for listing in re.findall(r"exactly (.*?)(?:\band with the newest|\.\s)", flat):
        for match in re.finditer(rf"\b({names})\s+([0-9][0-9.]*[0-9])", listing, re.I):
            yield match[1].lower(), match[2], match[0]


def test_bounds_parse():
    bounds = _bounds()
    assert bounds["scikit-learn"] == "1.6" and bounds["python"] == "3.10"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_pages_agree_with_pyproject(page):
    bounds = _bounds()
    for name, version, said in _statements(page.read_text(), bounds):
        bound = bounds[ALIASES.get(name, name)]
        assert _agrees(version, bound), (
            f"{page.name} says {said!r}, but pyproject.toml's lower bound of "
            f"{ALIASES.get(name, name)} is {bound}: change the page (the bounds are stated "
            f"once, in pyproject.toml)")


def test_index_lists_every_dependency_it_was_tested_with():
    """docs/index.md's list of tested lower bounds names every run-time dependency."""
    bounds = _bounds()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {re.split(r"[>=<\[ ]", req)[0].lower() for req in project["dependencies"]}
    said = {name for name, _, _ in _statements((ROOT / "docs" / "index.md").read_text(), bounds)}
    said = {ALIASES.get(name, name) for name in said}
    assert runtime <= said, f"docs/index.md does not state the bound of {sorted(runtime - said)}"


def test_a_wrong_bound_is_caught():
    bounds = {"scikit-learn": "1.6", "python": "3.10"}
    text = "the suite passed with exactly scikit-learn 1.4.2 and with the newest (scikit-learn 1.9)"
    stated = list(_statements(text, bounds))
    assert stated == [("scikit-learn", "1.4.2", "scikit-learn 1.4.2")]
    assert not _agrees("1.4.2", "1.6") and _agrees("1.6.1", "1.6")
    assert list(_statements("Python >= 3.9", bounds)) == [("python", "3.9", "Python >= 3.9")]
