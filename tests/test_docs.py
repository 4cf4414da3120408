"""The docs: the API reference is current, links resolve, the tutorial runs as written."""

import re
import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]


def test_api_reference_is_current(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["build_api.py", "--check"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(ROOT / "docs" / "build_api.py"), run_name="__main__")
    assert exc.value.code == 0, "docs/api.md is out of date: run python docs/build_api.py"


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
