"""``benchmarks/bench_real_data.py --paintings``: every fit scored with each painting (the
translation and the aligned painting, which reads no mass), the records keyed and
summarised apart, and the records written before the option read as the translation's;
and its resume past a last line cut short by a killed run."""

import json

import numpy as np
import pytest
import test_aligned_painting as _aligned

from helpers import load_benchmark, write_frames

route = _aligned.route  # 8 frames of 32 x 48: a fixture


def _fake_ways(seen):
    """``compare_ways`` and ``way_summary`` that record the predictions they are given."""
    def compare_ways(matchers, queries, database, predicted, words, names=None):
        seen.append(np.stack(predicted).copy())
        return [{"max_f": float(np.mean(predicted[0])) / 255}], None

    def way_summary(rows):
        return {"database": {"max_f": rows[0]["max_f"], "vs_best_direct": 0.0,
                             "vs_word_images": 0.0, "vs_blur": 0.0}}
    return compare_ways, way_summary


def test_run_one_scores_each_painting_from_one_fit(route, tmp_path, monkeypatch):
    import spacp.experiments as experiments

    bench = load_benchmark("bench_real_data")
    (tmp_path / "data").mkdir()
    data = write_frames(tmp_path / "data", route)
    seen = []
    compare_ways, way_summary = _fake_ways(seen)
    monkeypatch.setattr(experiments, "compare_ways", compare_ways)
    monkeypatch.setattr(experiments, "way_summary", way_summary)
    records = bench.run_one(data, "first", 20, 8, [0.5, 1.0], 0, frames=None,
                            paintings=("translation", "aligned"))
    got = [(r["painting"], r["mass"]) for r in records]
    assert got == [("translation", 0.5), ("translation", 1.0), ("aligned", 0.5),
                   ("aligned", 1.0)]
    # every frame and the moving ones: two calls a scoring; the aligned painting reads no
    # mass, so it is scored once and its record repeated under the second mass
    assert len(seen) == 2 * 3
    translation, aligned = seen[0], seen[4]
    assert not np.array_equal(translation, aligned)
    assert records[2]["summary"] == records[3]["summary"]
    assert records[0]["summary"] != records[2]["summary"]
    assert len({bench._key(r) for r in records}) == 4
    # the same fit: a run asking for the translation alone gives its records bit for bit
    seen.clear()
    alone = bench.run_one(data, "first", 20, 8, [0.5, 1.0], 0, frames=None)
    assert [r["summary"] for r in alone] == [r["summary"] for r in records[:2]]
    assert np.array_equal(seen[0], translation)


def test_main_resumes_and_tables_paintings_apart(tmp_path, monkeypatch, capsys):
    bench = load_benchmark("bench_real_data")
    fits = []

    def fake_run_one(data, half, n_segments, n_words, masses, seed, frames, members,
                     threshold, neighbors, paintings=("translation",)):
        fits.append((seed, tuple(paintings)))
        s = {"max_f": 0.5, "vs_best_direct": 0.0, "vs_word_images": 0.0, "vs_blur": 0.0}
        return [{"half": half, "n_segments": n_segments, "n_words": n_words, "mass": m,
                 "seed": seed, "n_vocabularies": members, "still_threshold": threshold,
                 "n_neighbors": k, "painting": p,
                 "summary": {"database": {**s, "max_f": 0.6 if p == "aligned" else 0.5}},
                 "summary_moving": {"database": s}}
                for k in neighbors for p in paintings for m in masses]

    monkeypatch.setattr(bench, "run_one", fake_run_one)
    out = tmp_path / "o.jsonl"
    s = {"max_f": 0.4, "vs_best_direct": 0.0, "vs_word_images": 0.0, "vs_blur": 0.0}
    old = {"half": "first", "n_segments": 64, "n_words": 81, "mass": 0.75, "seed": 0,
           "n_neighbors": 1, "summary": {"database": s}, "summary_moving": {"database": s}}
    out.write_text(json.dumps(old) + "\n")  # before --paintings: the translation's
    args = ["--data", str(tmp_path), "--out", str(out), "--segments", "64", "--words", "81",
            "--masses", "0.75", "--seeds", "0", "1", "--halves", "first", "--n-jobs", "1"]
    bench.main(args)
    assert fits == [(1, ("translation",))]  # seed 0's translation was already there
    fits.clear()
    bench.main(args + ["--paintings", "aligned", "translation", "aligned"])
    assert sorted(fits) == [(0, ("aligned", "translation")), (1, ("aligned", "translation"))]
    # (each fit scores the translation again: seed 0's old record is replaced)
    table = capsys.readouterr().out.split("every test frame:")[-1]
    rows = [line.split(" | ") for line in table.splitlines() if line.startswith("| 64 ")]
    assert [(r[4], r[6]) for r in rows[:2]] == [("aligned", "0.600 (0.600-0.600)"),
                                                ("translation", "0.500 (0.500-0.500)")]
    with pytest.raises(SystemExit):
        bench.main(args + ["--paintings", "mixed"])


def test_plot_draws_the_aligned_painting_once_whatever_the_masses(tmp_path, monkeypatch):
    """The aligned records repeat one scoring under every mass: one line, no mass named
    (not one line a mass, each hiding the last, labelled by a mass it never read)."""
    pytest.importorskip("matplotlib")
    from matplotlib.axes import Axes

    bench = load_benchmark("bench_real_data")
    drawn = []
    errorbar = Axes.errorbar

    def spy(self, x, y, *args, **kwargs):
        drawn.append((kwargs["label"], list(y)))
        return errorbar(self, x, y, *args, **kwargs)

    monkeypatch.setattr(Axes, "errorbar", spy)

    def rec(mass, painting, g):
        s = {"max_f": 0.5, "vs_best_direct": g, "vs_word_images": 0.0, "vs_blur": 0.0}
        return {"half": "first", "n_segments": 64, "n_words": 81, "mass": mass, "seed": 0,
                "n_neighbors": 1, "painting": painting,
                "summary": {"database": s, "queries": s}}

    records = [rec(m, p, g) for m in (0.5, 1.0)
               for p, g in (("translation", m / 10), ("aligned", 0.3))]
    records.append({k: v for k, v in rec(0.75, "translation", 0.2).items()
                    if k != "painting"})  # before --paintings: the translation's
    # another superpixel count's aligned fit, scored at mass 1.0 only: drawn too
    records.append({**rec(1.0, "aligned", 0.4), "n_segments": 128})
    bench.plot(records, tmp_path / "p.png")
    assert (tmp_path / "p.png").is_file()
    labels = [label for label, _ in drawn[:len(drawn) // 2]]  # the database panel
    assert labels == ["81 words, aligned", "81 words, mass 0.5", "81 words, mass 0.75",
                      "81 words, mass 1"]
    assert dict(drawn)["81 words, aligned"] == [0.3, 0.4]


def test_main_resumes_past_a_last_line_cut_short(tmp_path, monkeypatch, capsys):
    """Before: a run killed while writing a record left a cut line, and the next run
    stopped on it with json's "Expecting property name enclosed in double quotes"."""
    bench = load_benchmark("bench_real_data")
    fits = []

    def fake_run_one(data, half, n_segments, n_words, masses, seed, frames, members,
                     threshold, neighbors, paintings=("translation",)):
        fits.append(seed)
        s = {"max_f": 0.5, "vs_best_direct": 0.0, "vs_word_images": 0.0, "vs_blur": 0.0}
        return [{"half": half, "n_segments": n_segments, "n_words": n_words, "mass": m,
                 "seed": seed, "n_vocabularies": members, "still_threshold": threshold,
                 "n_neighbors": 1, "painting": "translation", "summary": {"database": s},
                 "summary_moving": {"database": s}} for m in masses]

    monkeypatch.setattr(bench, "run_one", fake_run_one)
    out = tmp_path / "o.jsonl"
    args = ["--data", str(tmp_path), "--out", str(out), "--segments", "64", "--words", "81",
            "--masses", "0.75", "--halves", "first", "--n-jobs", "1", "--seeds"]
    bench.main(args + ["0"])
    whole = out.read_text()
    out.write_text(whole + whole[:50])  # seed 1's record, as if killed mid-write
    fits.clear()
    bench.main(args + ["0", "1"])
    assert fits == [1]  # seed 0 kept, the cut record measured again
    lines = out.read_text().splitlines()
    assert [json.loads(line)["seed"] for line in lines] == [0, 1]
    assert "its last line is cut short" in capsys.readouterr().out
