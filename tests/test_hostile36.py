"""A hostile user's review of the refusal of masked arrays (commit 22bcb93: numpy.ma
refused in check_image, check_images, ImageSequence.from_array and AlignedDataset) and of
bench_real_data's --still-threshold and --words auto (commit 9f0daf5): each test says what
went wrong before its fix."""

import numpy as np
import pytest

from spacp import SuperpixelDescriptor, SuperpixelSegmenter
from spacp.datasets import ImageSequence
from spacp.types import Segmentation

from helpers import load_benchmark


def _masked(image):
    out = np.ma.masked_array(image, mask=np.zeros(image.shape, bool))
    out.mask.flat[0] = True
    return out


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (24, 40, 3), dtype=np.uint8) for _ in range(3)]


def test_a_matrix_image_is_read_as_the_array_it_holds(frames):
    """Before: an ``np.matrix`` grey image passed every check (it is an ndarray) and failed
    deep inside numpy, ``ValueError: shape too large to be a matrix.`` (np.matrix stays 2-D
    whatever is indexed: the segmenter's ``image[:, :, None]``), from the segmenter, the
    predictor and plotting; the values it holds are an image like any other."""
    grey = frames[0][:, :, 0]
    seg = SuperpixelSegmenter(n_segments=8)
    want = seg.transform(grey)
    for X in (np.matrix(grey), [np.matrix(grey)]):
        got = seg.transform(X)
        got = got if isinstance(got, Segmentation) else got[0]
        np.testing.assert_array_equal(got.labels, want.labels)
        assert type(got.image) is np.ndarray
    # a memmap and a read-only array are read as they are (not copied)
    ro = grey.copy()
    ro.flags.writeable = False
    np.testing.assert_array_equal(seg.transform(ro).labels, want.labels)


def test_memmap_frames_still_work(frames, tmp_path):
    stack = np.lib.format.open_memmap(tmp_path / "f.npy", "w+", np.uint8, (3, 24, 40, 3))
    stack[:] = np.stack(frames)
    stack.flush()
    mm = np.load(tmp_path / "f.npy", mmap_mode="r")
    seg = SuperpixelSegmenter(n_segments=8)
    want = seg.transform(frames)
    for got, w in zip(seg.transform(mm), want):
        np.testing.assert_array_equal(got.labels, w.labels)
    assert len(ImageSequence.from_array(mm)) == 3


def test_from_array_refuses_a_list_holding_a_masked_frame(frames):
    """Before: ``ImageSequence.from_array([frame, masked])`` stacked the list with
    ``np.asarray``, which drops the mask silently (the array and AlignedDataset's list were
    refused)."""
    with pytest.raises(ValueError, match=r"frames\[1\] is a masked array"):
        ImageSequence.from_array([frames[0], _masked(frames[1])])
    with pytest.raises(ValueError, match=r"frames\[0\] is a masked array"):
        ImageSequence.from_array((_masked(frames[0]),))
    assert len(ImageSequence.from_array(list(frames))) == 3


def test_blur_images_checks_its_images(frames):
    """Before: ``spacp.experiments.blur_images`` (the blur control, public) read its images
    with ``np.asarray``: a masked image was blurred with its mask dropped, silently, and a
    single image was iterated row by row (``IndexError: tuple index out of range``)."""
    from spacp.experiments import blur_images

    with pytest.raises(ValueError, match="image 1 is a masked array"):
        blur_images([frames[0], _masked(frames[1])], 1.0)
    with pytest.raises(ValueError, match="images is a masked array"):
        blur_images(np.ma.stack([_masked(f) for f in frames]), 1.0)
    with pytest.raises(ValueError, match="image 0 has NaN"):
        blur_images([np.full((8, 8), np.nan)], 1.0)
    one = blur_images(frames[0], 1.0)
    assert one.shape == frames[0].shape and one.dtype == np.uint8
    np.testing.assert_array_equal(one, blur_images([frames[0]], 1.0)[0])
    before = [f.copy() for f in frames]
    blur_images(frames, 1.0)
    for f, b in zip(frames, before):
        np.testing.assert_array_equal(f, b)


def test_the_descriptor_checks_the_image_of_a_hand_made_segmentation(frames):
    """Before: ``Segmentation.from_labels(image, labels)`` keeps its image unchecked, and
    ``SuperpixelDescriptor.transform`` described it as it was: a masked image with its mask
    dropped, NaN pixels into NaN-free looking descriptors, and an image of another size than
    the labels silently (descriptors of pixels the labels do not cover)."""
    labels = np.repeat(np.arange(4), 10)[None].repeat(24, 0)
    desc = SuperpixelDescriptor()
    ok = desc.transform(Segmentation.from_labels(frames[0], labels))
    assert ok.shape[0] == 4
    with pytest.raises(ValueError, match="image 1 is a masked array"):
        desc.transform([Segmentation.from_labels(frames[0], labels),
                        Segmentation.from_labels(_masked(frames[1]), labels)])
    with pytest.raises(ValueError, match="the image has NaN"):
        desc.transform(Segmentation.from_labels(np.full((24, 40), np.nan), labels))
    with pytest.raises(ValueError, match=r"image 0 is 12x10 pixels but its labels 40x24"):
        desc.transform([Segmentation.from_labels(np.zeros((10, 12, 3)), labels)])
    from spacp.descriptors import describe
    with pytest.raises(ValueError, match="the image is a masked array"):
        describe(Segmentation.from_labels(_masked(frames[1]), labels))


def test_the_vocabulary_checks_the_image_it_cuts_word_patches_from(frames):
    """Before: HierarchicalVocabulary.fit on hand-made SuperpixelFeatures cut the word
    patches from a masked segmentation image with its mask dropped, silently."""
    from spacp import HierarchicalVocabulary
    from spacp.types import SuperpixelFeatures

    labels = np.repeat(np.arange(4), 10)[None].repeat(24, 0)
    good = Segmentation.from_labels(frames[0], labels)
    d = SuperpixelDescriptor().transform(good)
    voc = HierarchicalVocabulary(n_words=4, depth=1, random_state=0)
    assert voc.fit([SuperpixelFeatures(good, d)] * 2).n_words_ == 4
    bad = SuperpixelFeatures(Segmentation.from_labels(_masked(frames[1]), labels), d)
    with pytest.raises(ValueError, match="image 1 is a masked array"):
        voc.fit([SuperpixelFeatures(good, d), bad])
    voc.transform(bad)  # words need no pixels: a masked image's words are its descriptors'


# ---------------------------------------------------------------- bench_real_data.py

@pytest.mark.parametrize("value", ["-1", "nan", "inf", "256", "x"])
def test_bench_real_data_refuses_a_still_threshold_out_of_range_when_parsing(value, capsys,
                                                                             tmp_path):
    """Before: ``--still-threshold`` was any float: -1, nan, inf and 256 were taken, the
    frames loaded, and the run failed in its first fit with scikit-learn's
    InvalidParameterError traceback (nan would also have been written to --out as NaN, a
    key no later run matches); now argparse refuses it as ``spacp fit`` does."""
    bench = load_benchmark("bench_real_data")
    with pytest.raises(SystemExit) as exc:
        bench.main(["--data", str(tmp_path), "--out", str(tmp_path / "o.jsonl"),
                    "--still-threshold", value])
    assert exc.value.code == 2
    assert "argument --still-threshold: expected grey levels in [0, 255]" in capsys.readouterr().err


def test_bench_real_data_orders_word_counts_as_numbers(monkeypatch):
    """Before: the table and the plot sorted the word counts as text (so that ``auto`` could
    sit among them), 1296 before 256; now numbers in order, ``auto`` last."""
    bench = load_benchmark("bench_real_data")
    s = {"max_f": 0.5, "vs_best_direct": 0.0, "vs_word_images": 0.0, "vs_blur": 0.0}
    records = [{"half": "first", "n_segments": 64, "n_words": w, "mass": 0.75, "seed": 0,
                "summary": {"database": s}} for w in ("auto", 1296, 256, 4096)]
    rows = bench.summarise(records).splitlines()[2:]
    assert [r.split(" | ")[1] for r in rows] == ["256", "1296", "4096", "auto"]
    pytest.importorskip("matplotlib")
    import matplotlib.axes

    labels = []
    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar",
                        lambda self, *a, label=None, **k: labels.append(label))
    monkeypatch.setattr(matplotlib.axes.Axes, "legend", lambda self, *a, **k: None)
    bench.plot(records, "/dev/null")
    assert labels[:4] == [f"{w} words, mass 0.75" for w in ("256", "1296", "4096", "auto")]


def test_extract_patches_checks_its_image():
    """Before: ``synthesis.extract_patches`` read any array with np.ascontiguousarray: a
    masked image lost its mask silently, an image of another size than the labels was cut
    where the labels said, uint8 pixels were taken as values up to 255."""
    from spacp.synthesis import extract_patches

    labels = np.repeat(np.arange(2), 2)[None].repeat(4, 0)
    image = np.zeros((4, 4, 3), np.float32)
    image[:, 2:] = 1.0
    seg = Segmentation.from_labels(image, labels)
    patches, weights = extract_patches(image.astype(np.float64), seg, size=2)
    assert weights.shape == (2, 2, 2)
    assert patches.dtype == np.float32 and patches[1].min() == 1.0 and patches[0].max() == 0.0
    with pytest.raises(ValueError, match="the image is a masked array"):
        extract_patches(_masked(image), seg, size=2)
    with pytest.raises(ValueError, match="the image is 5x4 pixels but the segmentation's labels 4x4"):
        extract_patches(np.zeros((4, 5, 3), np.float32), seg, size=2)
    with pytest.raises(ValueError, match=r"float RGB array of shape \(H, W, 3\) in \[0, 1\], got uint8"):
        extract_patches(np.zeros((4, 4, 3), np.uint8), seg, size=2)
    with pytest.raises(ValueError, match=r"the image is float with values in \[2, 2\]; float "
                       r"images must lie in \[0, 1\]$"):
        extract_patches(np.full((4, 4, 3), 2.0), seg, size=2)
    bad = image.copy()
    bad[3, 1, 2] = np.nan  # the first bad pixel named, as check_image names it
    with pytest.raises(ValueError, match=r"the image has NaN or inf pixels \(first at row 3, "
                       r"column 1\)"):
        extract_patches(bad, seg, size=2)
    assert np.isnan(bad[3, 1, 2])  # the caller's array untouched


def test_float_checks_compare_long_doubles_in_their_own_precision():
    """Before (the shared float check): the range was taken as Python floats, so a long
    double 1 + eps rounded to 1.0 and passed; ``extract_patches`` had refused it, and
    ``check_image`` let it through. A ragged list given to ``extract_patches`` failed with
    numpy's bare "setting an array element with a sequence" that named no image."""
    from spacp.synthesis import extract_patches

    if np.finfo(np.longdouble).eps >= np.finfo(np.float64).eps:
        pytest.skip("long double is float64 here")
    image = np.zeros((4, 4, 3), np.longdouble)
    image[2, 3, 1] = np.longdouble(1) + np.finfo(np.longdouble).eps
    seg = Segmentation.from_labels(image, np.repeat(np.arange(2), 2)[None].repeat(4, 0))
    msg = r"is float with values in \[0, 1\.0000000000000000001\]; float images must lie in \[0, 1\]"
    with pytest.raises(ValueError, match="the image " + msg + "$"):
        extract_patches(image, seg, size=2)
    with pytest.raises(ValueError, match="the image " + msg + r" \(or pass uint8"):
        SuperpixelSegmenter(n_segments=2).transform(image)
    with pytest.raises(ValueError, match="the image is not an array: setting an array element"):
        extract_patches([[[0.1, 0.2, 0.3]], [[0.1, 0.2]]], seg, size=2)


def test_aligned_scoring_refuses_sequences_of_different_lengths(frames):
    """Before: ``compare_ways`` and ``metrics.aligned_curve`` / ``aligned_evaluation`` scored
    aligned sequences of different lengths silently (a prediction one frame short shifted
    nothing and was scored against the diagonal), and one image given for a sequence was
    split into its rows ("image 0 is 40x1 pixels; too small")."""
    from spacp.experiments import compare_ways, seqslam_matchers
    from spacp.metrics import aligned_curve, aligned_evaluation
    from spacp.place_recognition import BriefGist

    f = frames * 4  # 12 frames
    with pytest.raises(ValueError, match="got source 12, target 12, predicted 11, word_images 12"):
        compare_ways(seqslam_matchers(2), f, f, f[:11], f)
    with pytest.raises(ValueError, match="source is one image"):
        compare_ways(seqslam_matchers(2), f[0], f, f, f)
    for function in (aligned_curve, aligned_evaluation):
        with pytest.raises(ValueError, match="the database has 12 frames but the queries 3"):
            function(BriefGist(), f, f[:3])
        with pytest.raises(ValueError, match="queries is one image"):
            function(BriefGist(), f, f[0])
    # with a ground truth the sequences need not be aligned
    gt = np.zeros((3, 12), bool)
    gt[np.arange(3), np.arange(3)] = True
    assert aligned_curve(BriefGist(), f, f[:3], ground_truth=gt).max_f_score() > 0


def test_the_demo_makes_no_report_folder_for_data_it_cannot_read(tmp_path):
    """Before: ``run_demo(data=missing, out=DIR)`` made DIR (empty) and then failed on the
    data; spacp leaves behind only what it wrote."""
    from spacp.demo import run_demo

    out = tmp_path / "report"
    with pytest.raises(FileNotFoundError):
        run_demo(data=tmp_path / "missing", out=out, quiet=True)
    assert not out.exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="out .*file is a file, not a folder"):
        run_demo(data=tmp_path / "missing", out=tmp_path / "file" / "report", quiet=True)
