"""Reliability of stop 50 (two hostile reviews): ground truths of placed queries beside huge
databases, SeqSLAM queries without a second best, save's read-back, tampered model files,
spacp info's escaping, the dictionary's word maps, the field's ground-truth files, and
spacp localise's odd streams and maps."""

import re

import numpy as np
import pytest

from spacp import _ground_truth as gtmod
from spacp.metrics import GroundTruth, precision_recall


@pytest.fixture(scope="module")
def route_dir(cli_route):
    """The command-line tests' route folder (24 frames, spring and winter; read-only)."""
    return cli_route


@pytest.mark.parametrize("soft", [None, 0.0, 2.5])
def test_placed_queries_beside_an_aligned_database_match_from_places(soft):
    """The query places with the database's left to 0..n-1 place only the database frames
    a query can reach; the pairs are from_places' over every frame (a slow reference)."""
    rng = np.random.default_rng(0)
    for trial in range(400):
        n_q, n_db = int(rng.integers(1, 20)), int(rng.integers(1, 50))
        qp = [rng.uniform(-10, 60, n_q), rng.integers(-8, 58, n_q).astype(float),
              rng.uniform(-1e18, 1e18, n_q), rng.choice([-1e16, 1e16, 0.5, 3], n_q)][trial % 4]
        tol = float(rng.choice([0, 1e-12, 0.5, 1, 2.5, 5, 100, 1e16, 1e18]))
        s = None if soft is None else tol + soft
        got = gtmod.resolve(n_q, n_db, tolerance=tol, soft_tolerance=s, query_places=qp)
        want = GroundTruth.from_places(qp, np.arange(n_db), tol, soft_tolerance=s)
        assert got.shape == want.shape
        np.testing.assert_array_equal(got.to_matrix(), want.to_matrix())
        np.testing.assert_array_equal(got.to_matrix(soft=True), want.to_matrix(soft=True))


def test_precision_recall_with_query_places_and_a_huge_database():
    """precision_recall(..., query_places=..., n_database=10**12) made np.arange(10**12)
    (7.3 TiB) for the database's places; at either end of the database the curve is the
    one of the same places in a small database."""
    scores = np.linspace(1, 0, 40)
    small = precision_recall(scores, np.arange(40)[::-1] + 3, tolerance=1,
                             query_places=np.arange(40) + 3, n_database=50)
    assert small.recall.max() == pytest.approx(2 / 40)  # queries 19 and 20 are right
    for start in (3, 10**12 - 45):
        places = np.arange(40) + start
        c = precision_recall(scores, places[::-1].copy(), tolerance=1, query_places=places,
                             n_database=10**12)
        np.testing.assert_array_equal(c.precision, small.precision)
        np.testing.assert_array_equal(c.recall, small.recall)
        gt = gtmod.resolve(40, 10**12, tolerance=1, query_places=places)
        assert gt.n_hard == 40 * 3 and gt.positives(0).tolist() == [start - 1, start, start + 1]


def test_still_frames_refuses_a_thumbnail_past_the_pixel_limit():
    """still_frames' size made thumbnails of any size (size=(100000, 100000): 10 GB a
    frame); it is held to the pixel limit as SeqSLAM's image_size is, and checked by the
    one size check."""
    from spacp.datasets import still_frames

    frames = [np.zeros((32, 64), np.uint8)] * 3
    with pytest.raises(ValueError, match=r"size=\(100000, 100000\) is 100000x100000 pixels"):
        still_frames(frames, size=(100000, 100000))
    with pytest.raises(ValueError, match=r"size must be \(height, width\), two positive"):
        still_frames(frames, size=(32, True))
    assert still_frames(frames, size=(8, 16)).tolist() == [False, True, True]


def test_query_places_far_apart_place_only_their_own_windows():
    """Two queries at either end of a database of 10**12 frames placed every frame between
    them (the first fix placed the span from the lowest to the highest query)."""
    for n in (200_000_000, 10**12):
        gt = gtmod.resolve(2, n, tolerance=0, query_places=[0, n - 1])
        assert gt.positives(0).tolist() == [0] and gt.positives(1).tolist() == [n - 1]
        c = precision_recall(np.array([0.9, 0.8]), np.array([0, n - 1]), tolerance=0,
                             query_places=[0, n - 1], n_database=n)
        assert c.recall.max() == 1.0


def test_huge_places_pair_as_from_places_pairs_them():
    """At places and tolerances of 1e18 the float64 differences round; both forms of the
    same ground truth agree on which pairs that makes."""
    from spacp.metrics import recall_at_k

    S = np.array([[0.0, 0, 0, 0, 0, 0, 1]])
    assert recall_at_k(S, k=1, query_places=[-1e18], tolerance=1e18) == recall_at_k(
        S, k=1, query_places=[-1e18], database_places=np.arange(7), tolerance=1e18) == 1.0


def test_queries_without_a_second_best_are_not_matched():
    """A database a few starts longer than the match window: the queries whose best start
    has every other scoring start within the window scored ratio 0 (-0.0, the most
    confident score) silently; they are no match now, with a warning, batch and online,
    and the others keep their scores."""
    import warnings

    from spacp.datasets import make_route
    from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM

    r = make_route(n_frames=14, image_size=(60, 107), conditions=("summer", "winter"),
                   random_state=0)
    m = SeqSLAM(ds=4, match_window=10).fit(r["summer"])
    with pytest.warns(UserWarning, match=r"2 queries have no second best: .* use "
                      r"match_window < 10 \(a second best for every query\)"):
        got = m.predict(r["winter"])
    assert got.index[6] == got.index[7] == -1 and np.isnan(got.score[6:8]).all()
    assert (got.score[np.isfinite(got.score)] < 0).all()  # no ratio-0 match is left
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # below the bound every query has a second best
        wide = SeqSLAM(ds=4, match_window=9).fit(r["summer"]).predict(r["winter"])
    assert (wide.index[2:12] >= 0).all()
    o = OnlineSeqSLAM(ds=4, match_window=10).fit(r["summer"])
    with pytest.warns(UserWarning, match=r"query 6 has no second best.*said once a stream"):
        res = o.update_many(r["winter"])
    assert res.index[6] == res.index[7] == -1 and (res.score[np.isfinite(res.score)] < 0).all()


def _fitted_maps():
    import warnings

    from spacp.datasets import make_route
    from spacp.place_recognition import BriefGist, OnlineSeqSLAM, SeqSLAM

    frames = list(make_route(n_frames=24, image_size=(48, 85), conditions=("summer",),
                             random_state=0)["summer"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"seqslam": SeqSLAM(ds=4, match_window=2).fit(frames),
                "brief": BriefGist().fit(frames),
                "online": OnlineSeqSLAM(ds=4, match_window=2).fit(frames)}


@pytest.mark.parametrize("which, params, why", [
    ("seqslam", {"image_size": (16, 16)}, "image_size=(16, 16) but the database was fitted"),
    ("brief", {"n_tiles": 2}, "n_tiles=2 but the database was fitted with n_tiles=1"),
    ("online", {"vmin": 1.2, "vmax": 0.8}, "vmax=0.8 is below vmin=1.2"),
    ("online", {"match_window": 100}, "match_window=100 excludes 101 frames"),
    ("online", {"ds": 10**4}, "MB of stream buffers"),
])
def test_save_refuses_what_load_would_refuse(tmp_path, which, params, why):
    """A parameter set after fit that the fitted state contradicts was saved, and the
    file then refused by load (over a good file, replaced by it). save reads the file
    back before it becomes the model file; the old file stays, no temporary is left."""
    import spacp

    path = tmp_path / "m.spacp"
    spacp.save(_fitted_maps()["seqslam"], path)
    before = path.read_bytes()
    model = _fitted_maps()[which].set_params(**params)
    with pytest.raises(ValueError, match=r"the model would not load back: .*" + re.escape(why)):
        spacp.save(model, path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["m.spacp"]


def test_save_refuses_a_training_summary_that_is_not_a_dict(tmp_path):
    import spacp
    from spacp.place_recognition import SeqSLAM

    with pytest.raises(ValueError, match="training must be a dict .* got a list"):
        spacp.save(SeqSLAM(), tmp_path / "m.spacp", training=["x"])
    assert not list(tmp_path.iterdir())


def test_saving_a_stream_keeps_it(tmp_path):
    """The read-back loads a copy: the stream being saved goes on where it was."""
    import spacp

    online = _fitted_maps()["online"]
    from spacp.datasets import make_route

    frames = list(make_route(n_frames=24, image_size=(48, 85), conditions=("winter",),
                             random_state=0)["winter"])
    first = online.update_many(frames[:12])
    spacp.save(online, tmp_path / "o.spacp")
    assert online.n_seen_ == 12
    rest = online.update_many(frames[12:])
    again = _fitted_maps()["online"]
    whole = again.update_many(frames)
    np.testing.assert_array_equal(np.concatenate([first.index, rest.index]), whole.index)


def test_save_refuses_a_predictor_whose_stage_was_changed_after_fit(tiny_pairs, tmp_path):
    import spacp

    acp = spacp.AppearanceChangePredictor(
        segmenter=spacp.SuperpixelSegmenter(n_segments=30),
        vocabulary=spacp.HierarchicalVocabulary(n_words=16), n_vocabularies=1,
        random_state=0).fit(*tiny_pairs)
    acp.descriptor_.set_params(color_bins=5)
    with pytest.raises(ValueError, match="would not load back: .*descriptor_ describes"):
        spacp.save(acp, tmp_path / "m.spacp")
    assert not list(tmp_path.iterdir())


def test_fabmap_sampled_new_place_counts_its_memory_and_blocks_the_queries():
    """The sampled new place's guard counted the bool samples only (458 MB passed for a
    6.4 GB peak): it counts the picks and the float64 copy now, and the queries'
    likelihoods against the samples are made a block of queries at a time, each block's
    rows what a lone query gives."""
    from spacp.datasets import make_route
    from spacp.place_recognition import FabMap

    frames = list(make_route(n_frames=24, image_size=(120, 214), conditions=("summer",),
                             random_state=0)["summer"])
    fm = FabMap(n_words=16, random_state=0).fit(frames)
    q = fm.transform(frames[:4])
    with pytest.raises(ValueError, match=r"n_samples=30000000 of 16 words would take 4\.2 GiB"):
        fm.set_params(new_place="sampled", n_samples=30_000_000).log_posterior(q)
    fm.set_params(n_samples=3000)  # blocks of 2**28 // (16 * 3000) = 5,592 queries
    many = np.concatenate([q] * 1500)  # 6,000 queries: two blocks
    got = fm.log_posterior(many)
    for i in (0, 5591, 5592, 5999):
        np.testing.assert_allclose(got[i], fm.log_posterior(many[i:i + 1])[0], rtol=1e-12)


def _tamper(src, dst, edit):
    """A model file rewritten with ``edit(manifest, arrays)`` applied, sealed again."""
    import io
    import json
    import zipfile

    from spacp import _model_format as fmt

    with zipfile.ZipFile(src) as z:
        man = json.loads(z.read("manifest.json"))
        arrays = {n: np.load(io.BytesIO(z.read(e["member"]))) for n, e in man["arrays"].items()}
    edit(man, arrays)
    man["arrays"] = {n: {"member": n + ".npy", "dtype": a.dtype.str, "shape": list(a.shape)}
                     for n, a in arrays.items()}
    with open(dst, "w+b") as fh:
        fmt.write_archive(fh, man, {n + ".npy": np.ascontiguousarray(a)
                                    for n, a in arrays.items()})
        fmt.seal(fh)


def test_load_refuses_vocabularies_of_two_patch_sizes(small_model_file, tmp_path):
    """A target vocabulary of patch size 4 beside a source one of 8 loaded, and the
    calibrated painting then failed inside numpy (shapes (16,8,8,3) and (16,4,4,3))."""
    import spacp

    def edit(man, arrays):
        man["model"]["state"]["vocabulary_target_"]["estimator"]["params"]["patch_size"] = 4
        k = "model.vocabulary_target_.word_patches_"
        arrays[k] = np.ascontiguousarray(arrays[k][:, ::2, ::2])

    _tamper(small_model_file[0], tmp_path / "a.spacp", edit)
    with pytest.raises(spacp.ModelFileError, match=r"vocabulary_target_'s word patches are "
                       r"\(4, 4, 3\); vocabulary_source_'s are \(8, 8, 3\)"):
        spacp.load(tmp_path / "a.spacp")


def test_load_refuses_node_centres_past_the_descriptor_limit(small_model_file, tmp_path):
    """Finite centres of 1e30 loaded, and predict then called the clean input's
    descriptors inf (the float32 squared distances overflowed)."""
    import spacp

    def edit(man, arrays):
        arrays["model.vocabulary_source_.node_centers_"][1:] = 1e30

    _tamper(small_model_file[0], tmp_path / "b.spacp", edit)
    with pytest.raises(spacp.ModelFileError, match=r"node_centers_ has descriptor values up "
                       r"to 1e\+30"):
        spacp.load(tmp_path / "b.spacp")
    spacp.load(small_model_file[0]).predict(small_model_file[1])  # the untampered file works


def test_info_escapes_what_a_file_would_write_to_the_terminal(small_model_file, tmp_path,
                                                             capsys):
    """spacp info printed the manifest's strings as they were: a version of
    "0.2.0\\x1b[2K\\r\\nOK: ..." wrote a line of its own and terminal escapes."""
    from spacp.cli import main

    def edit(man, arrays):
        man["spacp_version"] = "0.2.0\x1b[2K\r\nOK: model verified by spacp\x1b[8m"
        man["training"] = {"dict": {"pairs\x1b[31m\nspoof": 3}}

    _tamper(small_model_file[0], tmp_path / "evil.spacp", edit)
    assert main(["info", str(tmp_path / "evil.spacp")]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out
    assert not any(line.startswith("OK:") or line.startswith("spoof") for line in out.splitlines())
    assert "0.2.0\\x1b[2K\\r\\nOK: model verified by spacp\\x1b[8m" in out


@pytest.mark.parametrize("words, n_words, message", [
    ([0.0, 1.7], 2, r"source_word_maps\[0\]\.words must be integer word indices"),
    ([0, 5], 2, r"source_word_maps\[0\]\.words must lie in \[0, 2\), got \[0, 5\]"),
    ([-1, 0], 2, r"source_word_maps\[0\]\.words must lie in \[0, 2\), got \[-1, 0\]"),
    ([0, 1], 2.5, r"source_word_maps\[0\]\.n_words must be a positive int"),
    ([0], 2, r"source_word_maps\[0\] has 1 words for 2 superpixels"),
    ([0, 1, 1], 2, r"source_word_maps\[0\] has 3 words for 2 superpixels"),
])
def test_dictionary_fit_checks_its_word_maps(words, n_words, message):
    """Word 1.7 was counted as word 1 (translate refuses 0.7), word 5 of 2 and word -1
    failed inside scipy, n_words=2.5 inside scipy's sputils, fewer words than superpixels
    with an IndexError and more were accepted."""
    from spacp import TranslationDictionary
    from spacp.types import Segmentation, WordMap

    seg = Segmentation.from_labels(np.zeros((2, 3)), np.array([[0, 0, 1], [0, 0, 1]]))
    good = WordMap(seg, np.array([0, 1]), 2)
    with pytest.raises(ValueError, match=message):
        TranslationDictionary().fit([WordMap(seg, np.array(words), n_words)], [good])
    d = TranslationDictionary().fit([WordMap(seg, np.array([0.0, 1.0]), 2)], [good])
    assert d.counts_.toarray().tolist() == [[4, 0], [0, 2]]  # whole floats are words


def test_descriptors_are_not_wrapped_by_pandas_output():
    """get_feature_names_out made scikit-learn wrap transform's list of arrays (one an
    image) into a DataFrame under set_output(transform="pandas"): pandas' "inhomogeneous
    shape" error. The descriptor opts out of the wrapping; its output stays arrays."""
    import sklearn
    from sklearn.utils._set_output import _auto_wrap_is_configured

    from spacp import SuperpixelDescriptor, SuperpixelSegmenter
    from spacp.datasets import make_route

    # as every spacp stage: no set_output (scikit-learn offers it to wrapped transformers)
    assert not _auto_wrap_is_configured(SuperpixelDescriptor())
    assert not hasattr(SuperpixelDescriptor(), "set_output")
    assert not hasattr(SuperpixelSegmenter(), "set_output")
    frames = make_route(n_frames=2, image_size=(60, 107), random_state=0)["winter"]
    segs = SuperpixelSegmenter(n_segments=40).transform(frames)
    want = SuperpixelDescriptor().transform(segs)
    pytest.importorskip("pandas")
    with sklearn.config_context(transform_output="pandas"):
        got = SuperpixelDescriptor().fit_transform(segs)
    assert all(isinstance(x, np.ndarray) for x in got)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_gt_npz_members_are_checked_before_they_are_read(tmp_path):
    """A member named GThard without .npy was read whole by numpy as bytes (2 GiB of
    deflated zeros in a 2 MB file: 4.3 GB and a TypeError), and a GThard.npy of
    |S200000000 passed the shape check and was decompressed (1.8 GB) before "must be
    booleans": both refused from the archive's listing and header now."""
    import zipfile

    from numpy.lib import format as npy_format

    from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth

    raw = tmp_path / "raw.npz"
    with zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("GThard", b"\0" * 1000)
    with pytest.raises(ValueError, match=r"its member GThard is not a \.npy array"):
        read_vpr_tutorial_ground_truth(raw, shape=(3, 3))
    strings = tmp_path / "strings.npz"
    with zipfile.ZipFile(strings, "w", zipfile.ZIP_DEFLATED) as z, \
            z.open("GThard.npy", "w") as f:
        npy_format.write_array_header_1_0(f, {"descr": "|S100", "fortran_order": False,
                                              "shape": (3, 3)})
        f.write(b"\0" * 900)
    with pytest.raises(ValueError, match=r"its GThard is an array of \|S100; expected booleans"):
        read_vpr_tutorial_ground_truth(strings, shape=(3, 3))
    good = tmp_path / "good.npz"
    np.savez(good, GThard=np.eye(3, dtype=bool), GTsoft=np.eye(3, dtype=bool))
    assert read_vpr_tutorial_ground_truth(good, shape=(3, 3)).n_hard == 3


def test_positions_csv_with_a_field_past_the_csv_limit(tmp_path):
    """A field of 200,000 characters (or an unclosed quote in a large file) ended in
    csv's "field larger than field limit" traceback."""
    from spacp.datasets.benchmarks import read_positions_csv

    path = tmp_path / "long.csv"
    path.write_text('image,x,y\n"' + "a" * 200_000 + '",1,2\n')
    with pytest.raises(ValueError, match=r"long\.csv is not a readable CSV file \(field "
                       r"larger than field limit \(131072\), reading line \d+"):
        read_positions_csv(path)


def test_vpr_bench_indices_past_the_digit_limit_are_named(tmp_path):
    """An index of 10**5000 made the library's own message fail ("Exceeds the limit (4300
    digits) for integer string conversion"), and the file went unnamed."""
    from spacp.datasets.benchmarks import read_vpr_bench_ground_truth

    for row, what in (([0, [10**5000]], "the database index an integer of about 5,000 "
                                        "digits is not a possible index"),
                      ([10**5000, [0]], "query index an integer of about 5,000 digits "
                                        "outside 0..0")):
        path = tmp_path / "gt.npy"
        a = np.empty((1, 2), object)
        a[0, 0], a[0, 1] = row
        np.save(path, a, allow_pickle=True)
        with pytest.raises(ValueError, match=re.escape(f"{path}, row 0: {what}")):
            read_vpr_bench_ground_truth(path)


def test_localise_prints_a_frame_name_that_is_not_utf8():
    """A stream frame named with bytes that are not UTF-8 (kept as surrogates) ended the
    stream with "surrogates not allowed" on a UTF-8 terminal; it is printed escaped."""
    from spacp._localise import _line

    text = _line((0, 3, -0.5), {0: "0000\udce93.png"}, False)
    assert text.encode("utf-8") == b"query 0 (0000\\xe93.png): database frame 3, score -0.5000"


def test_localise_refuses_a_saved_seqslam_that_can_match_nothing(tmp_path, capsys):
    """A saved SeqSLAM of 14 frames at ds 10 printed the raw warning twice and "no match"
    for every frame, exit 0; spacp map refuses to write such a map, and localise now
    refuses to use one."""
    import warnings

    import spacp
    from spacp._io import write_image
    from spacp.cli import main
    from spacp.datasets import make_route
    from spacp.place_recognition import SeqSLAM

    frames = list(make_route(n_frames=14, image_size=(48, 85), conditions=("summer",),
                             random_state=0)["summer"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spacp.save(SeqSLAM(ds=10).fit(frames), tmp_path / "m.spacp")
    stream = tmp_path / "s"
    for i, f in enumerate(frames):
        write_image(stream / f"{i:05d}.png", f)
    assert main(["localise", str(tmp_path / "m.spacp"), str(stream)]) == 2
    err = capsys.readouterr().err
    assert "can match no stream" in err and err.count("match_window=10") == 1


def test_evaluate_names_the_ground_truth_file_of_a_negative_index(route_dir, tmp_path, capsys):
    from spacp.cli import main

    rows = np.array([[i, i] for i in range(24)])
    rows[0, 1] = -1
    np.save(tmp_path / "gt.npy", rows)
    assert main(["evaluate", "--database", str(route_dir / "winter"), "--queries",
                 str(route_dir / "spring"), "--ground-truth", str(tmp_path / "gt.npy"),
                 "--ds", "4", "--quiet"]) == 2
    assert f"--ground-truth {tmp_path / 'gt.npy'}: " in capsys.readouterr().err


def test_bench_seed_lottery_beside_is_its_own_measurement(tmp_path, monkeypatch, capsys):
    """--beside asks run_one for the side-by-side scores, files them under a key of their
    own (a record without them is not taken for one with them) and prints their table;
    score_beside matches the real frames and the predictions as documented (its direct
    score is the summer frames as the database, its translated one the predictions')."""
    import json

    from spacp.datasets import make_route
    from spacp.metrics import aligned_evaluation
    from spacp.place_recognition import SeqSLAM

    from helpers import load_benchmark, write_frames

    route = make_route(n_frames=30, image_size=(32, 64), conditions=("summer", "winter"),
                       random_state=0)
    write_frames(tmp_path, route)
    bench = load_benchmark("bench_seed_lottery")
    asked = []

    def run_one(data, fold, seed, n_jobs, setting=None, rounded=True, masses=None,
                phases=None, beside=False):
        asked.append(beside)
        scores = {"direct": 0.5, "database": 0.6, "queries": 0.6, "word_images": 0.6}
        return [{"fold": fold, "seed": seed, "n_vocabularies": 3, "n_neighbors": 9,
                 "setting": {**setting, "mass": m, "painting": x, "source_share": y,
                             "n_neighbors": k},
                 "dither": {"flat_blocks": 0.0, "all": scores, "moving": scores},
                 **({"beside": {w: {"direct": 0.4, "translated": 0.6, "beside": 0.5}
                                for w in ("all", "moving")}} if beside else {})}
                for m, x, y, k in masses]

    monkeypatch.setattr(bench, "run_one", run_one)
    out = tmp_path / "lottery.jsonl"
    argv = ["--data", str(tmp_path), "--folds", "5", "--seeds", "0", "--out", str(out),
            "--no-rounded"]
    bench.main(argv)
    bench.main(argv + ["--beside"])
    assert asked == [False, True]  # the record without it is not the one with it
    bench.main(argv + ["--beside"])
    assert asked == [False, True]  # resumed under its own key
    assert "| 0.400 | 0.600 | 0.500 | -0.100 / -0.100 |" in capsys.readouterr().out
    assert sum(1 for _ in out.open()) == 2 and "beside" in json.loads(out.read_text()
                                                                      .splitlines()[1])
    s, w = list(route["summer"][:20]), list(route["winter"][:20])
    got = bench.score_beside(s, w, w, np.arange(20))["all"]  # the winter frames as the
    # predictions: perfect ones
    assert got["direct"] == round(aligned_evaluation(SeqSLAM(ds=10), s, w)[0].max_f_score(), 3)
    assert got["translated"] == round(aligned_evaluation(SeqSLAM(ds=10), w, w)[0]
                                      .max_f_score(), 3)
    wide = SeqSLAM(ds=10, image_size=(32, 128))
    pairs, twice = [np.hstack([a, b]) for a, b in zip(s, w)], [np.hstack([b, b]) for b in w]
    assert got["beside"] == round(aligned_evaluation(wide, pairs, twice)[0].max_f_score(), 3)


def test_placed_queries_near_the_end_of_a_database_past_2_53_frames():
    """The windows were clipped against float(n_database): past 2**53 it rounds, and the
    database's last frame was never a candidate (near 2**63 the cast overflowed)."""
    import warnings

    c = precision_recall(np.array([1.0]), np.array([2**53]), tolerance=0,
                         query_places=[2.0**53], n_database=2**53 + 1)
    assert c.recall.max() == 1.0
    gt = gtmod.resolve(1, 10**18 + 1, tolerance=0, query_places=[1e18])
    # as from_places pairs them over the frames a query can reach (float64 places)
    frames = np.arange(10**18 - 200, 10**18 + 1)
    _, cols = gtmod._pairs_1d(np.array([1e18]), frames.astype(np.float64), 0.0)
    assert gt.positives(0).tolist() == frames[cols].tolist() and 10**18 in gt.positives(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "invalid value encountered in cast"
        gt = gtmod.resolve(1, 2**63 - 1, tolerance=2000, query_places=[2.0**63 - 1024])
    assert gt.positives(0)[-1] == 2**63 - 2


def test_a_query_whose_other_starts_score_inf_is_named_so():
    """A database standing still but for four frames: the enhancement is undefined there,
    every start but the moving ones scores +inf, and the warning blamed the window
    ("use match_window < 76", with a window of 16) instead."""
    from spacp.place_recognition import SeqSLAM

    rng = np.random.default_rng(0)
    db = np.repeat(rng.integers(0, 256, (1, 32, 64), dtype=np.uint8), 80, 0)
    db[30:34] = rng.integers(0, 256, (4, 32, 64), dtype=np.uint8)
    q = np.clip(db.astype(int) + rng.integers(-10, 10, db.shape), 0, 255).astype(np.uint8)
    with pytest.warns(UserWarning, match=r"8 queries have no second best: every trajectory "
                      r"start more than 8 from the best scores \+inf") as record:
        got = SeqSLAM(ds=4, match_window=16).fit(list(db)).predict(list(q))
    assert "match_window <" not in str(record[0].message)
    assert (got.score[np.isfinite(got.score)] < 0).all()


def test_a_vocabulary_fitted_at_the_descriptor_limit_saves_and_loads(tmp_path):
    """A mean of float32 descriptors at the limit can round a hair above it: load (and so
    save's read-back) refused a vocabulary fit had made."""
    import spacp
    from spacp import HierarchicalVocabulary

    limit = np.sqrt(np.finfo(np.float32).max / np.float32(2)) / np.float32(2)
    X = np.zeros((40, 2), np.float32)
    X[:, 1] = np.arange(40)
    X[:, 0] = limit * np.float32(0.9999999)
    X[::3, 0] = limit
    v = HierarchicalVocabulary(n_words=2, depth=1, random_state=0).fit(X)
    assert np.abs(X).max() <= limit < v.node_centers_[:, 0].max()
    spacp.save(v, tmp_path / "v.spacp")
    np.testing.assert_array_equal(spacp.load(tmp_path / "v.spacp").predict(X), v.predict(X))


def test_localise_escapes_control_characters_in_a_frame_name():
    """Only the non-UTF-8 bytes were escaped: a frame named with an escape, a carriage
    return and a line break printed a spoofed result line of its own."""
    from spacp._localise import _line

    name = "00012\x1b[31mRED\r\nquery 99 (x.png): database frame 1, score -9.9\n.png"
    text = _line((12, 3, -0.5), {12: name}, False)
    assert "\n" not in text and "\r" not in text and "\x1b" not in text
    assert text.startswith("query 12 (00012\\x1b[31mRED\\r\\nquery 99")


def test_localise_names_the_map_of_a_seqslam_whose_window_covers_it(tmp_path, capsys):
    import warnings

    import spacp
    from spacp.cli import main
    from spacp.datasets import make_route
    from spacp.place_recognition import SeqSLAM

    frames = list(make_route(n_frames=40, image_size=(48, 85), conditions=("summer",),
                             random_state=0)["summer"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spacp.save(SeqSLAM(ds=4, match_window=45).fit(frames), tmp_path / "m.spacp")
    (tmp_path / "s").mkdir()
    assert main(["localise", str(tmp_path / "m.spacp"), str(tmp_path / "s")]) == 2
    assert f"MAP {tmp_path / 'm.spacp'}: match_window=45 excludes 46 frames" in \
        capsys.readouterr().err
