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
    "nordland_experiments.py": ["--frames", "60", "--train", "30", "--only", "seqslam",
                                "brief", "pairs", "--data", None],
}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES) == sorted(CHECKS)


def _picture(path, min_h, min_w):
    from spacp._io import decode_image

    image, _ = decode_image(path)
    assert image.shape[0] >= min_h and image.shape[1] >= min_w, image.shape
    return image


def _check_route_montage(tmp_path, out):
    _picture(tmp_path / "route_montage.png", 32, 5 * 56)  # the five conditions side by side


def _check_nordland_fig9(tmp_path, out):
    _picture(tmp_path / "fig9.png", 240, 6 * 427)  # six columns of half-size frames


def _check_grid_search(tmp_path, out):
    rows = [ln for ln in out.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) == 12  # 2 superpixel counts x 2 word counts x 3 masses
    assert sorted(int(r.split("|")[1]) for r in rows)[0] == 1
    assert "best: {" in out and (tmp_path / "cache").is_dir()


def _check_nordland_experiments(tmp_path, out):
    import json

    for name in ("seqslam_sequence_lengths", "brief_gist_variants", "season_pairs"):
        doc = json.loads((tmp_path / "results" / f"{name}.json").read_text())
        assert doc["rows"] and all(0 <= r["max_f"] <= 1 for r in doc["rows"])
        assert (tmp_path / "results" / f"{name}.md").read_text().startswith(f"## {name}")


CHECKS = {"route_montage.py": _check_route_montage, "nordland_fig9.py": _check_nordland_fig9,
          "grid_search.py": _check_grid_search,
          "nordland_experiments.py": _check_nordland_experiments}


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name, tmp_path, monkeypatch, request, capsys):
    args = list(CASES[name])
    if None in args:
        args[args.index(None)] = str(request.getfixturevalue("shared_data"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [name] + args)
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    CHECKS[name](tmp_path, capsys.readouterr().out)
