import json

import numpy as np
import pytest

from spacp._io import decode_image
from spacp.cli import main
from spacp.demo import run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return out, run_demo(out=out, n_frames=60, image_size=(48, 85), quiet=True)


def test_demo_writes_the_report(demo):
    out, res = demo
    for name in ("results.json", "report.html", "precision_recall.png", "fig9_predictions.png",
                 "fig8_word_pairs.png"):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["summary"] == res["summary"]
    assert [(r["matcher"], r["ds"]) for r in on_disk["results"]] == [
        ("BRIEF-Gist", None), ("SeqSLAM", 4), ("SeqSLAM", 10), ("SeqSLAM", 20)]
    for r in on_disk["results"]:
        assert set(r["ways"]) == {"database", "queries"}
        assert {(x["translate"], x["input"]) for x in r["rows"]} == {
            (w, i) for w in ("database", "queries")
            for i in ("real", "predicted", "word images", "blurred")}
        for x in r["rows"]:
            assert 0 <= x["max_f"] <= 1 and 0 <= x["recall_at_100"] <= 1
            assert len(x["curve"]["recall"]) == len(x["curve"]["precision"])
    assert {"fit", "predict", "match", "total"} <= set(on_disk["timings_seconds"])
    assert on_disk["versions"]["numpy"] == np.__version__
    assert on_disk["data"]["train_frames"] == [0, 30]
    page = (out / "report.html").read_text()
    assert all(f'src="{n}"' in page for n in ("precision_recall.png", "fig9_predictions.png"))


def test_demo_table_says_what_it_measured(demo):
    _, res = demo
    assert res["translate"] == "database"
    lines = res["table"].splitlines()[2:]
    for line, r in zip(lines, res["results"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        best = max(x["max_f"] for x in r["rows"] if x["input"] == "real")
        assert float(cells[2]) == pytest.approx(best, abs=5e-4)
        for cell, way in ((cells[3], "database"), (cells[4], "queries")):
            mine = next(x["max_f"] for x in r["rows"]
                        if x["translate"] == way and x["input"] == "predicted")
            assert float(cell.split()[0]) == pytest.approx(mine, abs=5e-4)
        db = {x["input"]: x["max_f"] for x in r["rows"]
              if x["translate"] == "database" and x["database"] == "spring"}
        assert float(cells[5]) == pytest.approx(db["word images"], abs=5e-4)
        assert float(cells[6]) == pytest.approx(db["blurred"], abs=5e-4)
        helps = db["predicted"] > best and db["predicted"] > max(db["word images"], db["blurred"])
        assert cells[-1].startswith("yes") == helps
    metric_lines = res["metrics_table"].splitlines()[2:]
    assert len(metric_lines) == 2 * len(res["results"])
    for line in metric_lines[1::2]:  # the prediction rows: max F, R@100%P, AUC, R@1, R@5
        values = [float(c) for c in line.strip("|").split("|")[3:]]
        assert len(values) == 5 and all(0 <= v <= 1 for v in values)
    # a warning for every matcher where the chosen way lost to direct matching
    lost = [r for r in res["results"] if r["ways"]["database"]["vs_best_direct"] < 0]
    assert len(res["warnings"]) == len(lost)


def test_demo_montage_shows_queries_and_targets(demo):
    out, _ = demo
    sheet, _ = decode_image(out / "fig9_predictions.png")
    assert sheet.shape[0] > 4 * 48 and sheet.shape[1] > 4 * 85


def test_demo_cli_on_a_data_folder(tmp_path, capsys, nordland_small):
    # a short stretch of the real frames, written as a user's folder of conditions
    from spacp._io import write_image

    for c in ("summer", "winter"):
        for i in range(50):
            write_image(tmp_path / "data" / c / f"{i:05d}.png", nordland_small[c][600 + i])
    assert main(["demo", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "rep"),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "trained summer -> winter" in out and "| SeqSLAM | 10 |" in out
    assert "translated database" in out and "translated queries" in out
    assert (tmp_path / "rep" / "report.html").is_file()


def test_demo_rejects_bad_data(tmp_path, capsys):
    assert main(["demo", "--data", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 2
    assert "no folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["demo", "--data", str(tmp_path / "empty"), "--out", str(tmp_path)]) == 2
    assert "no sub-folders" in capsys.readouterr().err
