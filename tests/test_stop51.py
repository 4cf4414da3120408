"""Stop 51: holes found by adversarial use, closed (each test fails on the code before)."""
import io
import re
import tracemalloc
import zipfile

import numpy as np
import pytest

from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth
from spacp.metrics import GroundTruth


def _reference(path):
    """The slow reference: numpy reads the members whole, the matrix form converts them."""
    with np.load(path) as data:
        hard = data["GThard"].T
        soft = data["GTsoft"].T if "GTsoft" in data.files else None
    return GroundTruth.from_matrix(hard, soft)


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("dtype", [bool, np.uint8, ">i2", np.float32])
def test_a_gt_npz_read_a_block_at_a_time_is_numpys_reading(tmp_path, monkeypatch, order,
                                                            dtype):
    """GThard and GTsoft are streamed in blocks (made tiny here, so a block ends mid-row);
    the ground truth is the one numpy's whole matrices give, in either memory order."""
    import spacp.datasets.benchmarks as benchmarks

    monkeypatch.setattr(benchmarks, "_GT_CHUNK", 7)
    rng = np.random.default_rng(0)
    hard = rng.random((23, 17)) < 0.2  # (database, query), VPR_Tutorial's orientation
    soft = hard | (rng.random((23, 17)) < 0.2)
    path = tmp_path / "GT.npz"
    np.savez_compressed(path, GThard=np.asarray(hard, dtype=dtype, order=order),
                        GTsoft=np.asarray(soft, dtype=dtype, order=order))
    got = read_vpr_tutorial_ground_truth(path, shape=(17, 23))
    assert got == _reference(path)
    assert got.shape == (17, 23) and got.n_hard == hard.sum()
    assert got.n_ignored == (soft & ~hard).sum()


def test_a_gt_npz_without_a_shape_is_read_in_memory_of_its_positives(tmp_path):
    """Without ``shape=`` a GThard's header is all that bounds it: a 400 MB matrix of
    booleans (0.4 MB compressed, ten positives) was decompressed whole, and numpy
    allocated all of it; now the matrix is read a block at a time."""
    hard = np.zeros((20_000, 20_000), bool)
    hard[np.arange(10), np.arange(10)] = True
    path = tmp_path / "GT.npz"
    np.savez_compressed(path, GThard=hard)
    del hard
    tracemalloc.start()
    try:
        gt = read_vpr_tutorial_ground_truth(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert gt.shape == (20_000, 20_000) and gt.n_hard == 10
    assert gt.positives(3).tolist() == [3]
    assert peak < 64 * 2**20, peak


def _npz_of(path, array_bytes, header):
    member = io.BytesIO()
    from numpy.lib import format as npy_format

    npy_format.write_array_header_1_0(member, header)
    member.write(array_bytes)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("GThard.npy", member.getvalue())


@pytest.mark.parametrize("values, dtype", [(b"\x00\x02\x01\x00", "|b1"),
                                           (np.array([0, np.nan, 1, 0]).tobytes(), "<f8")],
                         ids=["a bool byte of 2", "a NaN"])
def test_a_gt_npz_of_values_other_than_0_and_1_is_named(tmp_path, values, dtype):
    path = tmp_path / "GT.npz"
    _npz_of(path, values, {"descr": dtype, "fortran_order": False, "shape": (2, 2)})
    with pytest.raises(ValueError, match=r"GT\.npz: its GThard must hold booleans \(0 or 1\)"):
        read_vpr_tutorial_ground_truth(path)


@pytest.mark.parametrize("shape", [(4,), (0, 3), (2, 2, 1)])
def test_a_gt_npz_not_a_matrix_is_named_by_its_shape(tmp_path, shape):
    path = tmp_path / "GT.npz"
    np.savez(path, GThard=np.zeros(shape, bool))
    with pytest.raises(ValueError, match=r"GT\.npz: its GThard has shape .*expected a "
                                         r"non-empty 2-D \(database, query\) matrix"):
        read_vpr_tutorial_ground_truth(path)


def test_a_gt_npz_whose_soft_and_hard_differ_in_shape_is_named(tmp_path):
    path = tmp_path / "GT.npz"
    np.savez(path, GThard=np.eye(3, dtype=bool), GTsoft=np.eye(4, dtype=bool))
    with pytest.raises(ValueError, match=r"GT\.npz: its GTsoft has shape \(4, 4\) but its "
                                         r"GThard \(3, 3\)"):
        read_vpr_tutorial_ground_truth(path)
    np.savez(path, GTsoft=np.eye(4, dtype=bool))
    with pytest.raises(ValueError, match=r"GT\.npz has no GThard \(it holds GTsoft\)"):
        read_vpr_tutorial_ground_truth(path)


# -- the estimators ----------------------------------------------------------------------


@pytest.mark.parametrize("backend, shape, n", [("opencv-slic", (10, 64), 1),
                                               ("opencv-slic", (2, 40), 4),
                                               ("opencv-slico", (20, 400), 4),
                                               ("opencv-slico", (2, 30), 1)])
def test_opencv_backends_do_not_crash_the_process_on_a_narrow_image(backend, shape, n):
    """OpenCV 4's SLIC segfaults when its region size passes twice the short side (SLICO
    at it): the whole interpreter died (exit 139) on a 64x10 frame asked for one
    superpixel. Run in a child process, so that a crash fails the test, not the run."""
    import subprocess
    import sys

    code = ("import numpy as np; from spacp import SuperpixelSegmenter; "
            f"s = SuperpixelSegmenter(n_segments={n}, backend={backend!r}).transform("
            f"np.zeros({shape + (3,)}, np.uint8)); "
            "import sys; sys.exit(0 if s.labels.shape == " f"{shape} else 3)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-500:])


@pytest.mark.parametrize("shape, n", [((500, 2), 50), ((400, 10), 20), ((300, 3), 30)])
def test_the_default_backend_counts_a_tall_strip_as_its_transpose(shape, n):
    """The seed grid's rows were not capped by the width: a 2x500 strip asked for 50
    superpixels got 112, its transpose 50."""
    from spacp.segmentation import segment

    rng = np.random.default_rng(0)
    img = rng.random(shape + (3,))
    tall = segment(img, n_segments=n).n_segments
    wide = segment(np.ascontiguousarray(img.transpose(1, 0, 2)), n_segments=n).n_segments
    assert abs(tall - n) <= 0.1 * n and abs(wide - n) <= 0.1 * n, (tall, wide)


def test_the_seed_grid_of_a_wide_image_is_as_it_was():
    """The columns' way round is taken only where it is strictly closer: on images at least
    as wide as tall (every frame the benchmarks fit) the grid is the rows' way's, an
    independent copy of which is written here."""
    from spacp._slic import grid_shape

    def rows_way(h, w, n):
        step = np.sqrt(h * w / n)
        best = None
        for ny in {max(1, int(np.floor(h / step))), max(1, int(np.ceil(h / step)))}:
            nx = min(max(1, int(round(n / ny))), w)
            if best is None or abs(ny * nx - n) < best[0]:
                best = (abs(ny * nx - n), min(ny, h), nx)
        return best[1:]

    for h, w in [(32, 64), (48, 85), (120, 214), (480, 854), (7, 300), (40, 40)]:
        for n in range(1, min(h * w, 3000), 7):
            assert grid_shape(h, w, n) == rows_way(h, w, n), (h, w, n)


def test_the_vocabulary_stops_when_nothing_is_left_to_split():
    """depth=10**7 looped ten million empty levels (8 s), 2**62 never returned; depth is
    now at most 64, and a deep tree that stops growing is the shallow tree it equals."""
    import time

    from sklearn.utils._param_validation import InvalidParameterError

    from spacp import HierarchicalVocabulary

    X = np.random.default_rng(0).random((200, 4)).astype(np.float32)
    t = time.perf_counter()
    deep = HierarchicalVocabulary(n_words=4, depth=64, random_state=0).fit(X)
    assert time.perf_counter() - t < 30
    shallow = HierarchicalVocabulary(n_words=4, depth=2, random_state=0).fit(X)
    np.testing.assert_array_equal(deep.cluster_centers_, shallow.cluster_centers_)
    for bad in (dict(depth=65), dict(depth=2**62), dict(max_iter=2**63), dict(max_iter=10_001)):
        with pytest.raises(InvalidParameterError, match=next(iter(bad))):
            HierarchicalVocabulary(n_words=4, **bad).fit(X)


@pytest.mark.parametrize("seed", [True, np.True_, False, -1, 2**32])
def test_random_state_refuses_bools_and_seeds_numpy_cannot_take(seed, tiny_pairs):
    """random_state=True was silently seed 1 (the predictions of random_state=1)."""
    from sklearn.utils._param_validation import InvalidParameterError

    import spacp
    from spacp.datasets import make_route
    from spacp.place_recognition import FabMap

    X = np.random.default_rng(0).random((50, 4)).astype(np.float32)
    with pytest.raises(InvalidParameterError, match="random_state"):
        spacp.HierarchicalVocabulary(n_words=4, random_state=seed).fit(X)
    with pytest.raises(InvalidParameterError, match="random_state"):
        spacp.AppearanceChangePredictor(random_state=seed).fit(*tiny_pairs)
    with pytest.raises(InvalidParameterError, match="random_state"):
        FabMap(random_state=seed).fit(tiny_pairs[0])
    with pytest.raises(InvalidParameterError, match="random_state"):
        make_route(4, image_size=(16, 24), random_state=seed)


@pytest.fixture(scope="module")
def fitted(tiny_pairs):
    import spacp

    return spacp.AppearanceChangePredictor(
        segmenter=spacp.SuperpixelSegmenter(n_segments=20),
        vocabulary=spacp.HierarchicalVocabulary(n_words=16, depth=2), n_vocabularies=1,
        random_state=0).fit(*tiny_pairs)


@pytest.mark.parametrize("params, named", [(dict(n_jobs=0), "n_jobs"), (dict(n_jobs=2.5), "n_jobs"),
                                           (dict(verbose="x"), "verbose"),
                                           (dict(vocabulary__n_jobs=0), "n_jobs")])
@pytest.mark.parametrize("method", ["predict", "word_images"])
def test_parameters_read_at_prediction_are_checked_after_set_params(fitted, tiny_pairs,
                                                                    params, named, method):
    """joblib's "n_jobs == 0 in Parallel has no meaning", a TypeError of range() for 2.5
    and one of '>' for verbose='x' named no parameter."""
    import copy

    from sklearn.utils._param_validation import InvalidParameterError

    model = copy.deepcopy(fitted).set_params(**params)
    with pytest.raises(InvalidParameterError, match=f"The '{named}' parameter"):
        getattr(model, method)(tiny_pairs[0][:1])


def test_a_vocabulary_of_your_own_without_random_state_is_named(tiny_pairs):
    """One that is not spacp's: an AttributeError of ``_fit`` in fit's streaming test, then
    (with that mended) sklearn's "Invalid parameter 'random_state' for estimator"."""
    from sklearn.base import BaseEstimator

    import spacp

    class Words(BaseEstimator):
        def __init__(self, n_words=16):
            self.n_words = n_words

        def fit(self, X, y=None):
            self.v_ = spacp.HierarchicalVocabulary(n_words=self.n_words, depth=2,
                                                   random_state=0).fit(X)
            return self

        def predict(self, X):
            return self.v_.predict(X)

    acp = spacp.AppearanceChangePredictor(segmenter=spacp.SuperpixelSegmenter(n_segments=20),
                                          vocabulary=Words(), random_state=0)
    with pytest.raises(ValueError, match="vocabulary Words takes no random_state"):
        acp.fit(*tiny_pairs)


def test_translation_fit_checks_the_word_centres():
    """Too few rows: an IndexError inside the fallback; a 1-D array numpy's AxisError; too
    many rows, or NaN centres (every unseen word then fell back to word 0), accepted."""
    from spacp import TranslationDictionary
    from spacp.types import Segmentation, WordMap

    seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
    src, dst = [WordMap(seg, np.array([1, 0]), 5)], [WordMap(seg, np.array([0, 1]), 2)]
    good = np.random.default_rng(0).random((5, 3))
    fitted = TranslationDictionary().fit(src, dst, source_centers=good)
    assert fitted.source_fallback_[:2].tolist() == [0, 1]
    for bad, says in [(good[:3], r"has shape \(3, 3\); expected one centre a source word, "
                                 r"\(5, d\)"),
                      (good[:, 0], r"has shape \(5,\)"),
                      (np.vstack([good, good]), r"has shape \(10, 3\)"),
                      (np.full((5, 3), np.nan), "holds NaN or inf")]:
        with pytest.raises(ValueError, match="source_centers " + says):
            TranslationDictionary().fit(src, dst, source_centers=bad)


# -- the command line and its files --------------------------------------------------------


def test_a_fifo_is_not_replaced_by_an_atomic_write(tmp_path):
    """A FIFO (or a device: `spacp map -o /dev/null` as root) given as the output became a
    regular file, written by the rename."""
    import os

    from spacp._io import write_bytes_atomic

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"fifo is a FIFO, not a regular file"):
        write_bytes_atomic(fifo, b"x")
    assert fifo.is_fifo()


def test_a_replaced_file_keeps_its_permissions(tmp_path):
    """A 0600 model rewritten became 0644: a private file world-readable."""
    import os
    import stat

    from spacp._io import write_bytes_atomic

    path = tmp_path / "private.bin"
    path.write_bytes(b"old")
    os.chmod(path, 0o600)
    write_bytes_atomic(path, b"new")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and path.read_bytes() == b"new"


def _copy_model(cli_model, tmp_path):
    import shutil

    copy = tmp_path / "m.spacp"
    shutil.copyfile(cli_model, copy)
    return copy


def test_evaluate_and_map_refuse_to_write_over_their_inputs(cli_route, cli_model, tmp_path,
                                                            capsys):
    """`--out` equal to the model (or the ground truth) replaced it with JSON, `map -o`
    equal to `--model` replaced the model with the map, and `--out DB/00000.png` a
    database frame."""
    from spacp.cli import main

    model = _copy_model(cli_model, tmp_path)
    before = model.read_bytes()
    db, q = str(cli_route / "winter"), str(cli_route / "spring")
    gt = tmp_path / "gt.npy"
    np.save(gt, np.eye(24, dtype=bool))
    gt_before = gt.read_bytes()
    cases = [
        (["evaluate", "--database", db, "--queries", q, "--model", str(model),
          "--out", str(model)], "--out .*m.spacp is --model"),
        (["evaluate", "--database", db, "--queries", q, "--ground-truth", str(gt),
          "--out", str(gt)], "--out .*gt.npy is --ground-truth"),
        (["evaluate", "--database", db, "--queries", q,
          "--out", str(cli_route / "winter" / "new.png")],
         "--out .*new.png is an image's name inside --database"),
        (["map", db, "--model", str(model), "-o", str(model)], "-o .*m.spacp is --model"),
    ]
    for argv, says in cases:
        assert main(argv + ["--quiet"]) == 2, argv
        assert re.search(says, capsys.readouterr().err), argv
    assert model.read_bytes() == before and gt.read_bytes() == gt_before
    assert not (cli_route / "winter" / "new.png").exists()


def test_fit_refuses_a_model_named_as_an_image_in_its_training_folders(cli_route, tmp_path,
                                                                       capsys):
    """`fit -o SOURCE/00039.png` wrote a zip over a training frame; the next fit failed."""
    import shutil

    from spacp.cli import main

    src = tmp_path / "src"
    shutil.copytree(cli_route / "spring", src)
    frame = sorted(src.glob("*.png"))[3]
    before = frame.read_bytes()
    assert main(["fit", "--source", str(src), "--target", str(cli_route / "winter"), "-o",
                 str(frame), "--quiet"]) == 2
    assert "is an image's name inside --source" in capsys.readouterr().err
    assert frame.read_bytes() == before


@pytest.mark.parametrize("option, value, says", [("--seed", "-1", "expected an integer from 0"),
                                                 ("--seed", "99999999999", "4294967295"),
                                                 ("--n-jobs", "0", "got 0")])
def test_fit_refuses_a_bad_seed_or_job_count_before_it_makes_its_cache(cli_route, tmp_path,
                                                                       capsys, option, value,
                                                                       says):
    """They were refused by scikit-learn's random_state / n_jobs (not the option's name),
    after the cache folder had been made and marked: a stray cache was left behind."""
    from spacp.cli import main

    out = tmp_path / "f.spacp"
    with pytest.raises(SystemExit) as exit_:
        main(["fit", "--source", str(cli_route / "spring"), "--target",
              str(cli_route / "winter"), "-o", str(out), option, value, "--quiet"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert option in err and says in err
    assert not (tmp_path / "f.spacp.cache").exists() and not out.exists()


def test_online_seqslam_gives_the_batch_similarity_and_is_scored(tiny_pairs):
    """OnlineSeqSLAM's decision_function (and so aligned_evaluation) failed with "the truth
    value of an array ... is ambiguous": its per-query search had taken the name of the
    batch's search, which similarity calls."""
    import warnings

    from spacp.metrics import aligned_evaluation
    from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM

    db, q = tiny_pairs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        online = OnlineSeqSLAM(ds=4, match_window=2).fit(db)
        batch = SeqSLAM(ds=4, match_window=2).fit(db)
        np.testing.assert_array_equal(online.decision_function(q), batch.decision_function(q))
        curve, recalls = aligned_evaluation(OnlineSeqSLAM(ds=4, match_window=2), db, q)
    assert len(curve.precision) == len(curve.recall) and set(recalls) >= {1}


def test_a_command_started_with_stdout_closed_ends_without_a_traceback(cli_model):
    """`spacp info MODEL >&-`: AttributeError: 'NoneType' object has no attribute 'flush'."""
    import subprocess
    import sys

    done = subprocess.run(f"{sys.executable} -m spacp info {cli_model} >&-", shell=True,
                          capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr[-800:]
    assert b"Traceback" not in done.stderr


def _fit(route, out, *extra):
    from spacp.cli import main

    return main(["fit", "--source", str(route / "spring"), "--target", str(route / "winter"),
                 "-o", str(out), "--n-superpixels", "40", "--n-words", "16",
                 "--vocabularies", "1", *extra])


def test_a_cache_in_use_by_another_fit_is_refused(cli_route, tmp_path, capsys):
    """Two fits on one cache deleted each other's entries and mark, the second then left
    an unmarked folder that every later --cache refused (and with one -o, one failed
    after writing its model)."""
    from spacp._io import cache_folder

    cache = tmp_path / "shared"
    with cache_folder(cache, keep=True):  # another run holds it
        assert _fit(cli_route, tmp_path / "b.spacp", "--cache", str(cache), "--quiet") == 2
        assert "is in use by another spacp run" in capsys.readouterr().err
        assert not (tmp_path / "b.spacp").exists()
    assert _fit(cli_route, tmp_path / "b.spacp", "--cache", str(cache), "--quiet") == 0
    assert not cache.exists()  # spacp made it (the holder above): removed, empty


def test_a_cache_folder_is_private_and_one_every_user_can_write_is_refused(cli_route,
                                                                           tmp_path, capsys):
    """Its entries are joblib's pickles: a planted one ran code on the next fit."""
    import os
    import stat

    kept = tmp_path / "kept"
    assert _fit(cli_route, tmp_path / "a.spacp", "--cache", str(kept), "--keep-cache",
                "--quiet") == 0
    assert stat.S_IMODE(kept.stat().st_mode) == 0o700
    shared = tmp_path / "open"
    shared.mkdir()
    os.chmod(shared, 0o777)
    assert _fit(cli_route, tmp_path / "b.spacp", "--cache", str(shared), "--quiet") == 2
    assert "can be written by every user (mode 777)" in capsys.readouterr().err
    assert not any(shared.iterdir())


def test_the_model_file_does_not_depend_on_the_job_count_or_progress(cli_route, tmp_path):
    """`--n-jobs 2` stored n_jobs=2 in the file: its SHA-256 differed, and `spacp predict`
    refused a folder the identical model had made ("made by another model")."""
    one, two = tmp_path / "one.spacp", tmp_path / "two.spacp"
    assert _fit(cli_route, one, "--quiet") == 0
    assert _fit(cli_route, two, "--n-jobs", "2") == 0
    assert one.read_bytes() == two.read_bytes()


def test_fit_names_which_of_x_and_y_holds_the_bad_image():
    """Both read "image 1 is float with values in [...]"."""
    import spacp

    good, bad = np.zeros((8, 8)), np.full((8, 8), 2.0)
    with pytest.raises(ValueError, match=r"^y: image 1 is float with values in \[2, 2\]"):
        spacp.AppearanceChangePredictor().fit([good, good], [good, bad])
    with pytest.raises(ValueError, match=r"^X: image 1 is float"):
        spacp.AppearanceChangePredictor().fit([good, bad], [good, good])


def test_the_vocabulary_names_lists_it_cannot_fit(tiny_pairs):
    """A list of per-image descriptor arrays (SuperpixelDescriptor.transform's output) gave
    numpy's "inhomogeneous shape", a generator "float() argument must be ...", one
    non-SuperpixelFeatures in a list numpy's error, and mixed dimensions concatenate's."""
    import spacp
    from spacp import HierarchicalVocabulary, SuperpixelDescriptor, SuperpixelSegmenter

    segs = SuperpixelSegmenter(n_segments=20).transform(tiny_pairs[0][:3])
    descs = SuperpixelDescriptor().transform(segs)
    feats = [spacp.SuperpixelFeatures(s, d) for s, d in zip(segs, descs)]
    voc = HierarchicalVocabulary(n_words=4, depth=2, random_state=0)
    cases = [(descs, r"X is a list of 3 descriptor arrays .*np\.concatenate"),
             ((d for d in descs), "X is a generator"),
             ([descs[0]] + feats[1:], r"X\[0\] is a ndarray, not SuperpixelFeatures"),
             (feats[:1] + [spacp.SuperpixelFeatures(segs[1], descs[1][:, :31])],
              r"X\[1\] has descriptors of shape \(\d+, 31\), X\[0\] of \(\d+, 159\)")]
    for X, says in cases:
        with pytest.raises(ValueError, match=says):
            voc.fit(X)
    # what it names works
    assert voc.fit(np.concatenate(descs)).n_words_ == voc.fit(feats).n_words_ == 4


def test_the_stage_functions_name_what_they_were_given(tiny_pairs):
    """segment() of a list: "too many values to unpack"; describe() of an array: an
    AttributeError of .image; SuperpixelDescriptor.transform(None): "'NoneType' object is
    not iterable"; TranslationDictionary.fit(word_map, word_map): "'WordMap' object is not
    iterable"."""
    from spacp import SuperpixelDescriptor, TranslationDictionary
    from spacp.descriptors import describe
    from spacp.segmentation import segment
    from spacp.types import Segmentation, WordMap

    img = tiny_pairs[0][0]
    with pytest.raises(ValueError, match="segment takes one image, got 2"):
        segment([img, img], n_segments=8)
    assert segment([img], n_segments=8).n_segments == segment(img, n_segments=8).n_segments
    with pytest.raises(ValueError, match="the segmentation is a ndarray, not a Segmentation"):
        describe(img)
    for bad in (None, img):
        with pytest.raises(ValueError, match="expected a Segmentation or a list of them"):
            SuperpixelDescriptor().transform(bad)
    seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
    wm = WordMap(seg, np.array([1, 0]), 2)
    with pytest.raises(ValueError, match=r"source_word_maps is a WordMap; expected a list"):
        TranslationDictionary().fit(wm, wm)


def test_a_positions_csv_with_extra_fields_or_digit_separators_is_named(tmp_path):
    """A row of more fields than the header was read as if it had none extra, and 1_000
    (Python's digit separator, no CSV's number) as 1000."""
    from spacp.datasets.benchmarks import read_positions_csv

    path = tmp_path / "p.csv"
    path.write_text("image,x,y\na.png,1,2,\nb.png,3,4\n")  # a trailing empty field: fine
    assert len(read_positions_csv(path)[0]) == 2
    path.write_text("image,x,y\na.png,1,2,9\n")
    with pytest.raises(ValueError, match=r"p\.csv, line 2: 4 fields, the header has 3"):
        read_positions_csv(path)
    path.write_text("image,x,y\na.png,1_000,2\n")
    with pytest.raises(ValueError, match=r"line 2: a coordinate of a\.png is not a number"):
        read_positions_csv(path)


def test_model_files_fitted_before_the_narrower_bounds_still_load(small_model_file, tmp_path):
    """Files written before this change may hold random_state=True, depth=70 or
    max_iter=20000 (fit took them then; they matter only to a fit): load had refused
    them ("must be an int in the range [1, 64]"), and so predict and evaluate --model."""
    from sklearn.base import clone
    from sklearn.utils._param_validation import InvalidParameterError

    import spacp

    path, frame = small_model_file
    model = spacp.load(path)
    model.set_params(random_state=True)
    for voc in (model.vocabulary_source_, model.vocabulary_target_):
        voc.set_params(depth=70, max_iter=20_000, random_state=True)
    old = tmp_path / "old.spacp"
    spacp.save(model, old)  # as a file of then
    loaded = spacp.load(old)
    assert loaded.random_state is True and loaded.vocabulary_source_.depth == 70
    np.testing.assert_array_equal(loaded.predict(frame), spacp.load(path).predict(frame))
    with pytest.raises(InvalidParameterError, match="random_state"):
        clone(loaded).fit([frame, frame], [frame, frame])


# -- the third review, of the fixes above --------------------------------------------------


def test_a_corrupt_lzma_member_of_a_gt_npz_is_named(tmp_path):
    """A deflated or bz2 member corrupted gave "not a readable .npz"; an LZMA one a raw
    _lzma.LZMAError."""
    member = io.BytesIO()  # long enough that the header is read before the damage
    np.save(member, np.random.default_rng(0).random((1000, 1000)) < 0.5)
    path = tmp_path / "GT.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_LZMA) as z:
        z.writestr("GThard.npy", member.getvalue())
    data = bytearray(path.read_bytes())
    end = data.rindex(b"PK\x01\x02")  # the central directory: the data ends before it
    for i in range(end - 40, end - 10):  # the data's end, past the .npy header
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"GT\.npz is not a readable \.npz"):
        read_vpr_tutorial_ground_truth(path)


def test_object_arrays_of_stage_outputs_are_still_taken(tiny_pairs):
    """np.array(segmentations, dtype=object) and object arrays of WordMaps worked before
    the lists were checked; only arrays of numbers are refused."""
    from spacp import SuperpixelDescriptor, SuperpixelSegmenter, TranslationDictionary
    from spacp.types import Segmentation, WordMap

    segs = SuperpixelSegmenter(n_segments=20).transform(tiny_pairs[0][:2])
    boxed = np.empty(2, dtype=object)
    boxed[:] = segs
    got = SuperpixelDescriptor().transform(boxed)
    for a, b in zip(got, SuperpixelDescriptor().transform(segs)):
        np.testing.assert_array_equal(a, b)
    seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
    maps = np.empty(1, dtype=object)
    maps[0] = WordMap(seg, np.array([1, 0]), 2)
    assert TranslationDictionary().fit(maps, maps).counts_.nnz == 2


def test_a_one_element_list_of_descriptor_arrays_is_named():
    from spacp import HierarchicalVocabulary

    D = np.random.default_rng(0).random((50, 4)).astype(np.float32)
    with pytest.raises(ValueError, match=r"X is a list of 1 descriptor arrays"):
        HierarchicalVocabulary(n_words=4, depth=2).fit([D])


def test_the_route_refuses_seeds_its_landscape_would_wrap(capsys):
    """The landscape's hash takes the seed modulo 2**32: 4294967296 drew seed 0's places
    (the same house, the same tree), a new route only in name."""
    from sklearn.utils._param_validation import InvalidParameterError

    from spacp.cli import build_parser
    from spacp.datasets import make_route

    assert build_parser().parse_args(["route", "--seed", "4294967295"]).seed == 2**32 - 1
    with pytest.raises(SystemExit):
        build_parser().parse_args(["route", "--seed", "4294967296"])
    assert "expected an integer from 0 to 4294967295" in capsys.readouterr().err
    with pytest.raises(InvalidParameterError, match="random_state"):
        make_route(4, image_size=(16, 24), random_state=2**32)


def test_a_lock_file_that_is_a_hard_link_is_refused_and_its_file_kept(tmp_path):
    """A `.spacp-lock` hard-linked to another file: the lock wrote its process id into
    that file (and removed the link); a cache every user can write got its lock written
    before it was refused."""
    import os

    from spacp._io import cache_folder, folder_lock

    victim = tmp_path / "victim"
    victim.write_text("precious")
    folder = tmp_path / "f"
    folder.mkdir()
    os.link(victim, folder / ".spacp-lock")
    with pytest.raises(ValueError, match="which is a hard link to another file"), folder_lock(folder):
        pass
    open_ = tmp_path / "open"
    open_.mkdir()
    os.chmod(open_, 0o777)
    os.link(victim, open_ / ".spacp-lock")
    with pytest.raises(ValueError, match="can be written by every user"), cache_folder(open_):
        pass
    assert victim.read_text() == "precious" and (open_ / ".spacp-lock").exists()


def test_fit_refuses_a_cache_that_is_its_model_file_by_another_spelling(cli_route, tmp_path,
                                                                        capsys, monkeypatch):
    """`-o q.spacp --cache sub/../q.spacp` trained fully, then failed ("q.spacp is a
    folder"); `-o C/m.spacp --cache C` worked once, then its rerun found C "not empty"; a
    dangling symbolic link as the cache gave only "File exists"."""
    import os

    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    for out, cache, says in [("q.spacp", "sub/../q.spacp", "are the same path"),
                             ("C/m.spacp", "C", "lies inside --cache C"),
                             ("d.spacp", "dangling", "is a symbolic link to nothing")]:
        assert _fit(cli_route, out, "--cache", cache, "--quiet") == 2
        assert says in capsys.readouterr().err
        assert not (tmp_path / out).exists()


def test_evaluate_refuses_to_write_over_a_predictions_manifest(cli_route, cli_model, tmp_path,
                                                               capsys):
    from spacp.cli import main

    preds = tmp_path / "P"
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--model", str(cli_model), "--predictions",
                 str(preds), "--out", str(preds / ".spacp-predictions.json"), "--quiet"]) == 2
    assert "is one of spacp's own files" in capsys.readouterr().err


def test_a_parallel_fit_with_stdout_closed_ends_without_a_traceback(cli_route, tmp_path):
    """joblib's workers flush stdout as they start: with `>&-` (stdout None) a fit with
    --n-jobs 2 failed with AttributeError: 'NoneType' object has no attribute 'flush'."""
    import subprocess
    import sys

    out = tmp_path / "m.spacp"
    cmd = (f"{sys.executable} -m spacp fit --source {cli_route / 'spring'} --target "
           f"{cli_route / 'winter'} -o {out} --n-superpixels 40 --n-words 16 "
           "--vocabularies 1 --n-jobs 2 --quiet >&-")
    done = subprocess.run(cmd, shell=True, capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr[-800:]
    assert out.is_file()


def test_evaluate_and_map_show_their_long_steps_unless_quiet(cli_route, tmp_path, capsys):
    """`spacp evaluate --matcher fabmap` on 1,783 pairs ran 45 s with nothing on stderr, and
    `spacp map` without --model showed nothing either (so its --quiet did nothing)."""
    from spacp.cli import main

    db, q = str(cli_route / "winter"), str(cli_route / "spring")
    assert main(["evaluate", "--database", db, "--queries", q, "--matcher", "brief-gist"]) == 0
    err = capsys.readouterr().err
    assert "direct: 24 queries against 24 database frames (brief-gist) ..." in err
    assert re.search(r"direct: done in \d+\.\d s", err)
    assert main(["map", q, "-o", str(tmp_path / "m.spacp"), "--ds", "4"]) == 0
    assert f"describing 24 frames of {q} ..." in capsys.readouterr().err
    assert main(["evaluate", "--database", db, "--queries", q, "--matcher", "brief-gist",
                 "--quiet"]) == 0
    assert main(["map", q, "-o", str(tmp_path / "m2.spacp"), "--ds", "4", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_an_image_too_small_for_the_superpixels_is_named_by_its_index(tiny_pairs, fitted):
    """fit, predict, word_images and score said "n_segments=30 is more than the 20 pixels
    of the image (5x4)", naming no image (SuperpixelSegmenter.transform said "image 1")."""
    import spacp

    big, small = tiny_pairs[0][0], np.zeros((5, 4))
    acp = spacp.AppearanceChangePredictor(segmenter=spacp.SuperpixelSegmenter(n_segments=30))
    with pytest.raises(ValueError, match=r"^X: n_segments=30 is more than the 20 pixels of "
                                         r"image 1 \(4x5\)"):
        acp.fit([big, small], [big, small])
    for method in ("predict", "word_images"):
        with pytest.raises(ValueError, match=r"^X: n_segments=20 is more than the 16 pixels "
                                             r"of image 1 \(4x4\)"):
            getattr(fitted, method)([big, np.zeros((4, 4))])


# -- the fourth review ---------------------------------------------------------------------


def test_a_fitted_matcher_with_a_file_s_random_state_true_still_matches(tiny_pairs):
    """A FabMap file of 8f7ca12 with random_state=True loaded but every transform (so
    similarity, match, aligned_evaluation) refused it; the value mattered to fit only."""
    from spacp.place_recognition import FabMap

    db, q = tiny_pairs
    fm = FabMap(n_words=16, random_state=1).fit(db)
    want = fm.similarity(fm.transform(q))
    fm.random_state = True  # as such a file loads
    np.testing.assert_array_equal(fm.similarity(fm.transform(q)), want)


@pytest.mark.parametrize("closed", ["2>&-", ">&- 2>&-"])
def test_a_parallel_fit_with_stderr_closed_ends_well(cli_route, tmp_path, closed):
    """The null device took fd 2 itself, not inheritable: the loky workers started with
    stderr None and failed (faulthandler)."""
    import subprocess
    import sys

    out = tmp_path / "m.spacp"
    cmd = (f"{sys.executable} -m spacp fit --source {cli_route / 'spring'} --target "
           f"{cli_route / 'winter'} -o {out} --n-superpixels 40 --n-words 16 "
           f"--vocabularies 1 --n-jobs 2 --quiet {closed}")
    done = subprocess.run(cmd, shell=True, capture_output=True, timeout=300)
    assert done.returncode == 0 and out.is_file()


def test_main_called_with_stdout_set_to_none_leaves_the_file_alone(cli_model, monkeypatch):
    """A caller's sys.stdout = None made main() point the live fd 1 at /dev/null."""
    import os
    import sys

    from spacp.cli import main

    before = os.fstat(1)
    monkeypatch.setattr(sys, "stdout", None)
    assert main(["info", str(cli_model)]) == 0
    after = os.fstat(1)
    assert (before.st_dev, before.st_ino) == (after.st_dev, after.st_ino)


def test_outputs_inside_a_predictions_folder_still_to_be_made_are_refused(cli_route, cli_model,
                                                                          tmp_path, capsys):
    """`map -o P/.spacp-predictions.json --predictions P` replaced the manifest with the map
    (and `-o P/.spacp-lock` became the next run's lock); `evaluate --out EP/00000.png`
    with EP still to be made replaced a prediction."""
    from spacp.cli import main

    preds = tmp_path / "P"
    assert main(["map", str(cli_route / "winter"), "--model", str(cli_model), "--predictions",
                 str(preds), "-o", str(preds / ".spacp-predictions.json"), "--quiet"]) == 2
    assert re.search(r"is one of spacp.s own files .* inside --predictions", capsys.readouterr().err)
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--model", str(cli_model), "--predictions",
                 str(tmp_path / "EP"), "--out", str(tmp_path / "EP" / "00000.png"),
                 "--quiet"]) == 2
    assert "is an image's name inside --predictions" in capsys.readouterr().err
    assert not preds.exists() and not (tmp_path / "EP").exists()


def test_a_symbolic_link_loop_is_an_error_not_a_traceback(cli_route, tmp_path, capsys,
                                                          monkeypatch):
    """Path.resolve() raised RuntimeError "Symlink loop" out of fit and evaluate."""
    import os

    from spacp.cli import main

    monkeypatch.chdir(tmp_path)
    os.symlink("loopy", "loopy")
    assert _fit(cli_route, "m.spacp", "--cache", "loopy", "--quiet") == 2
    assert _fit(cli_route, "loopy/m.spacp", "--quiet") == 2
    assert main(["evaluate", "--database", str(cli_route / "winter"), "--queries",
                 str(cli_route / "spring"), "--out", "loopy/r.json", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("error:") == 3


def test_a_model_inside_a_kept_cache_is_taken_and_a_refused_cache_untouched(cli_route,
                                                                            tmp_path, capsys):
    """`-o KC/m.spacp --cache KC --keep-cache` ran twice before, and was refused after the
    check for a model inside the cache (which only an emptied cache needs); a folder
    refused as a cache had its `.spacp-lock` deleted by the lock taken before the claim."""
    kept = tmp_path / "kc"
    for _ in range(2):
        assert _fit(cli_route, kept / "m.spacp", "--cache", str(kept), "--keep-cache",
                    "--quiet") == 0
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "a.txt").write_text("mine")
    (foreign / ".spacp-lock").write_text("mine too")
    assert _fit(cli_route, tmp_path / "f.spacp", "--cache", str(foreign), "--quiet") == 2
    assert "is not empty and is not a spacp cache" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == [".spacp-lock", "a.txt"]
    assert (foreign / ".spacp-lock").read_text() == "mine too"
