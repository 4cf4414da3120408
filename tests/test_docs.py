"""The docs: the API reference covers every public name, links resolve, the tutorial
runs as written."""

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import spacp

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]


def _reference_modules():
    """The modules docs/api.rst lists (autosummary builds a page for each at build time)."""
    text = (ROOT / "docs" / "api.rst").read_text()
    block = text.split(".. autosummary::", 1)[1]
    return re.findall(r"^   (spacp[\w.]*)$", block, re.M)


def test_every_public_name_is_in_the_api_reference():
    """Every class and function of a public module's __all__ is documented through a
    module that docs/api.rst lists (the reference is generated from those modules)."""
    listed = _reference_modules()
    assert "spacp" in listed and "spacp.datasets" in listed
    covered = set()
    for name in listed:
        module = importlib.import_module(name)
        covered |= {id(getattr(module, attr)) for attr in module.__all__}
    missing = []
    for info in pkgutil.walk_packages(spacp.__path__, "spacp."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and id(obj) not in covered:
                missing.append(f"{info.name}.{attr}")
    assert not missing, (f"public but not in the API reference: {missing}; list their module "
                         f"in docs/api.rst, or export them from a module listed there")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    text = page.read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name} links to missing {target}"


def test_tutorial_runs_as_written(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "tutorial.md").read_text(),
                        re.S)
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for block in blocks:
        exec(compile(block, "tutorial.md", "exec"), namespace)
    assert len(namespace["predicted"]) == 60
    assert namespace["search"].best_score_ >= 0
