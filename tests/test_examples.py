import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# every example with small parameters; None marks those that need the shared data
CASES = {
    "route_montage.py": ["--frames", "4", "--size", "32", "56"],
    "nordland_fig9.py": ["--train", "3", "--rows", "1", "--n-superpixels", "150",
                         "--n-words", "81", "--data", None],
    "grid_search.py": ["--frames", "40", "--size", "48", "85", "--cache", "cache"],
    "nordland_experiments.py": ["--frames", "80", "--train", "40", "--only", "seqslam",
                                "brief", "pairs", "--data", None],
}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name, tmp_path, monkeypatch, request):
    args = list(CASES[name])
    if None in args:
        args[args.index(None)] = str(request.getfixturevalue("shared_data"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [name] + args)
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    assert any(tmp_path.iterdir())
