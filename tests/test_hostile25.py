"""A hostile user's review of ``default_predictor`` taking three members below 854x480 and
of ``bench_seed_lottery.py``'s ``--pairs`` and several ``--mass`` values (commit a4c54e4):
each test says what went wrong before its fix."""

import json

import numpy as np
import pytest

from spacp.experiments import default_predictor

from helpers import load_benchmark, write_frames


@pytest.mark.parametrize("shape", [(32,), 32, (0, 64), (-32, 64), (32.5, 64), ("32", "64"),
                                   (32, 64, 3, 1), (True, 64), None])
def test_default_predictor_refuses_a_shape_that_is_not_a_frames(shape):
    """Before: ``(32,)`` and ``32`` failed with an IndexError or TypeError from inside,
    ``(0, 64)`` and ``(-32, 64)`` (with numpy's divide-by-zero warnings) gave a predictor of
    8 superpixels, strings and floats were read as numbers."""
    with pytest.raises(ValueError, match=r"image_shape must be \(H, W\) or \(H, W, C\)"):
        default_predictor(shape, 100)


def test_default_predictor_refuses_an_image_for_its_shape():
    """Before: ``default_predictor(image, n)`` (the image, not its ``.shape``) failed inside
    with numpy's "only length-1 arrays can be converted"."""
    with pytest.raises(ValueError, match=r"image_shape .*array of shape \(32, 64, 3\).*\.shape"):
        default_predictor(np.zeros((32, 64, 3), np.uint8), 100)


@pytest.mark.parametrize("n_train", [0, -5, 2.5, "10", None, True, float("nan"),
                                     float("inf")])
def test_default_predictor_refuses_a_bad_number_of_training_pairs(n_train):
    """Before: 0 and 2.5 gave a predictor (81 words for no pairs), -5 failed inside numpy
    ("ufunc 'floor' not supported": a complex fourth root), nan and inf with a conversion
    error, strings and None with a TypeError from the arithmetic."""
    with pytest.raises(ValueError, match="n_train must be a positive number of training pairs"):
        default_predictor((32, 64), n_train)


def test_default_predictor_still_takes_shapes_as_the_library_gives_them():
    for shape in ((32, 64), [32, 64], (32, 64, 3), np.array([32, 64]),
                  (np.int64(32), np.int64(64)), (1, 1)):
        assert default_predictor(shape, np.int64(5)).n_vocabularies == 3
    assert default_predictor((480, 854, 3), 1).n_vocabularies == 1


# ---------------------------------------------------------------- bench_seed_lottery.py

@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """A folder of 12 aligned 64x32 summer/winter frames (what --data names)."""
    from spacp.datasets import make_route

    route = make_route(n_frames=12, image_size=(32, 64), conditions=("summer", "winter"),
                       random_state=0)
    return write_frames(tmp_path_factory.mktemp("h25_frames"), route)


def _record(fold, seed, setting, members):
    scores = {"direct": 0.5, "database": 0.6, "queries": 0.6, "word_images": 0.6}
    return {"fold": fold, "seed": seed, "n_train": 10, "n_test": 2, "n_moving": 2,
            "fit_seconds": 1.0, "setting": setting, "n_segments": 400, "n_words": 81,
            "mass": setting.get("mass") or 0.75, "n_vocabularies": members,
            "dither": {"flat_blocks": 0.0, "all": scores, "moving": scores}}


@pytest.fixture
def lottery(monkeypatch):
    """The benchmark with its fit replaced: ``calls`` lists every (fold, seed, masses) fitted
    (the masses of the (mass, painting) pairs it was asked to score, and the pairs
    themselves where a painting other than the default's is among them)."""
    bench = load_benchmark("bench_seed_lottery")
    calls = []

    def run_one(data, fold, seed, n_jobs, setting=None, rounded=True, masses=None, phases=None):
        # (mass, painting, source share) triples: listed as masses, or as (mass, painting)
        # pairs where no share is asked for
        paintings, shares = {x for _, x, _ in masses}, {y for _, _, y in masses}
        calls.append((fold, seed, [m for m, _, _ in masses] if paintings | shares == {None}
                      else [(m, x) for m, x, _ in masses] if shares == {None}
                      else list(masses)))
        members = setting.get("vocabularies") or 3
        return [_record(fold, seed, {**setting, "mass": m, "painting": x, "source_share": y},
                        members) for m, x, y in masses]

    monkeypatch.setattr(bench, "run_one", run_one)
    # these runs are about masses, paintings, shares and resuming: the default's count
    # taken as the descent's, whose records carry no count (test_hostile44 has the soft one)
    monkeypatch.setattr(bench, "default_neighbors", lambda data: 1)
    return bench, calls


def test_a_record_of_the_old_one_member_default_is_not_taken_for_the_default(
        lottery, frames, tmp_path):
    """Before: a record the one-member default wrote (setting ``vocabularies: None``) had
    the key of the three-member default's run, so resuming an old lottery.jsonl skipped
    every fit and printed one member's numbers for a run of the default."""
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    old = _record(5, 0, {"segments": None, "words": None, "mass": None, "vocabularies": None},
                  1)
    out.write_text(json.dumps(old) + "\n")
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out)])
    assert calls == [(5, 0, [None])]
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["n_vocabularies"] for r in records] == [1, 3]
    # and the run after it resumes from the three members' record
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out)])
    assert len(calls) == 1
    # the old records are still the one-member run's
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--vocabularies", "1"])
    assert len(calls) == 1


def test_a_last_line_cut_short_is_measured_again(lottery, frames, tmp_path, capsys):
    """Before: ``json.loads`` of the cut line stopped the resumed run with a
    JSONDecodeError; and appending after a line without its newline would have glued the
    next record onto it."""
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    setting = {"segments": None, "words": None, "mass": None, "vocabularies": 3,
               "pairs": None}
    whole = json.dumps(_record(5, 0, setting, 3))
    cut = json.dumps(_record(5, 1, setting, 3))[:57]
    out.write_text(whole + "\n" + cut)
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "1", "--out", str(out)])
    assert calls == [(5, 1, [None])]  # seed 0 resumed, seed 1 measured again
    lines = out.read_text().splitlines()
    assert [json.loads(line)["seed"] for line in lines] == [0, 1]
    assert "cut short" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.tmp"))


def test_a_bad_line_before_the_last_is_an_error_naming_it(lottery, frames, tmp_path):
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    out.write_text("{not json\n" + json.dumps(_record(5, 0, {}, 3)) + "\n")
    before = out.read_text()
    with pytest.raises(ValueError, match=r"lottery.jsonl, line 1: not a JSON record"):
        bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out)])
    assert out.read_text() == before and calls == []


def test_a_mass_given_twice_is_fitted_and_recorded_once(lottery, frames, tmp_path):
    """Before: ``--mass 0.75 0.75`` scored 0.75 twice from the fit and appended two
    identical records."""
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--mass", "0.75", "1.0", "0.75"])
    assert calls == [(5, 0, [0.75, 1.0])]
    assert len(out.read_text().splitlines()) == 2


@pytest.mark.parametrize("argv", [["--folds", "6"], ["--folds", "-1"], ["--pairs", "1"],
                                  ["--pairs", "100000"], ["--mass", "0.75", "2"],
                                  ["--mass", "0"]])
def test_bad_folds_pairs_and_masses_are_refused_before_any_fit(lottery, frames, tmp_path,
                                                               argv, capsys):
    """Before: ``--folds -1`` fitted fold 5 and recorded it as fold -1, ``--folds 6``
    failed with an IndexError after loading the frames, ``--pairs`` out of range only
    once a fold was loaded, and a mass out of (0, 1] after a whole fit (``--mass 0.75 2``:
    the first mass's record written, then the second refused by predict)."""
    bench, calls = lottery
    with pytest.raises(SystemExit):
        bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0",
                    "--out", str(tmp_path / "l.jsonl"), *argv])
    assert calls == []
    assert argv[0] in capsys.readouterr().err


def test_translation_stages_fits_the_one_member_model_it_paints_from(monkeypatch):
    """Before: bench_translation_stages.py took ``default_predictor`` as it comes, three
    members since a4c54e4, so its translated predictions averaged three members while its
    aligned control painted from the first member's words only (and no longer from the
    grid's one-member models the docs compare it with)."""
    import spacp.experiments

    bench = load_benchmark("bench_translation_stages")
    seen = []

    class Stop(Exception):
        pass

    def spy(*args, **kwargs):
        acp = default_predictor(*args, **kwargs)
        seen.append(acp.n_vocabularies)
        raise Stop

    images = [np.zeros((32, 64, 3), np.uint8)] * 4
    monkeypatch.setattr(bench, "load_fold", lambda data, fold: (
        images, images, np.arange(2), np.arange(2, 4), np.arange(2)))
    monkeypatch.setattr(spacp.experiments, "default_predictor", spy)
    with pytest.raises(Stop):
        bench.run_one("unused", 5, 128, 256, 0, 1)
    assert seen == [1]


# ---------------------------------------------------------------- spacp fit

def test_spacp_fit_says_how_many_members_it_fitted(frames, tmp_path, capsys):
    """Before: ``spacp fit`` said "N training pairs, W source and W target words, S
    superpixels an image" whether it fitted one member or (the default below 854x480 since
    a4c54e4) three, at 2.6 times the time; and ``--help`` gave the mass's default as 1.0
    (0.75 below 854x480)."""
    import spacp
    from spacp.cli import main

    for extra, members, said in (([], 3, "3 members"), (["--vocabularies", "1"], 1, "1 member ")):
        out = tmp_path / f"m{members}.spacp"
        assert main(["fit", "--source", str(frames / "summer"), "--target",
                     str(frames / "winter"), "-o", str(out), "--quiet", "--n-words", "9",
                     *extra]) == 0
        assert said in capsys.readouterr().out
        assert spacp.load(out).n_vocabularies == members
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "0.75 on smaller frames" in " ".join(capsys.readouterr().out.split())


def test_translation_stages_resumes_past_a_last_line_cut_short(monkeypatch, frames, tmp_path):
    """Before: its resume read every line with ``json.loads``, so a run killed while writing
    a record stopped every later run with a JSONDecodeError."""
    bench = load_benchmark("bench_translation_stages")
    calls = []

    def run_one(data, fold, n_segments, n_words, seed, n_jobs):
        calls.append(seed)
        return {"fold": fold, "n_segments": n_segments, "n_words": n_words, "seed": seed}

    monkeypatch.setattr(bench, "run_one", run_one)
    monkeypatch.setattr(bench, "table", lambda records: "")
    out = tmp_path / "stages.jsonl"
    whole = json.dumps({"fold": 5, "n_segments": 128, "n_words": 256, "seed": 0})
    out.write_text(whole + "\n" + whole.replace('"seed": 0', '"seed": 1')[:30])
    bench.main(["--data", str(frames), "--settings", "128x256", "--seeds", "0", "1",
                "--out", str(out)])
    assert calls == [1]
    assert [json.loads(line)["seed"] for line in out.read_text().splitlines()] == [0, 1]


def test_paintings_are_scored_from_one_fit_and_resume_apart(lottery, frames, tmp_path):
    """``--painting translation aligned``: one fit scores both (the painting is read at
    prediction time); a record written before the option (no painting in its setting) is
    the translation's, so resuming it fits again only for the aligned painting."""
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    old = _record(5, 0, {"segments": None, "words": None, "mass": None, "vocabularies": 3,
                         "pairs": None}, 3)
    out.write_text(json.dumps(old) + "\n")
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--painting", "translation", "aligned"])
    assert calls == [(5, 0, [(None, "aligned")])]
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--painting", "aligned", "--mass", "0.75", "1.0"])
    assert calls[1:] == [(5, 0, [(0.75, "aligned"), (1.0, "aligned")])]
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--painting", "translation", "aligned"])
    assert len(calls) == 2  # both resumed
    with pytest.raises(SystemExit):
        bench.main(["--data", str(frames), "--out", str(out), "--painting", "mixed"])


def test_source_shares_are_scored_from_one_fit_and_resume_apart(lottery, frames, tmp_path):
    """``--source-share 0 0.25``: one fit scores both (the share is read at prediction
    time); a record written before the option (no share in its setting) is share 0's, so
    resuming it fits again only for 0.25; a share out of [0, 1] is refused before any fit."""
    bench, calls = lottery
    out = tmp_path / "lottery.jsonl"
    old = _record(5, 0, {"segments": None, "words": None, "mass": None, "vocabularies": 3,
                         "pairs": None, "painting": None}, 3)
    out.write_text(json.dumps(old) + "\n")
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--source-share", "0", "0.25"])
    assert calls == [(5, 0, [(None, None, 0.25)])]
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--source-share", "0.25", "0.5", "0.25", "--painting", "translation",
                "aligned"])
    assert calls[1:] == [(5, 0, [(None, None, 0.5), (None, "aligned", 0.25),
                                 (None, "aligned", 0.5)])]
    bench.main(["--data", str(frames), "--folds", "5", "--seeds", "0", "--out", str(out),
                "--source-share", "0.0", "0.25"])
    assert len(calls) == 2  # both resumed
    for bad in ("1.5", "-0.1"):
        with pytest.raises(SystemExit):
            bench.main(["--data", str(frames), "--out", str(out), "--source-share", bad])
    assert len(calls) == 2
