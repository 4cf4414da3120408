"""Hostile round on the data loaders (stop 47): folders whose entries are not what their
names say, frame numbers written twice, and extract_frames' pattern."""

import os
import warnings

import numpy as np
import pytest

from spacp._io import ImageReadError, write_image
from spacp.datasets import extract_frames, load_nordland, load_sequence


def _frames(folder, names, value=0):
    for i, name in enumerate(names):
        write_image(folder / name, np.full((8, 8, 3), value + i, np.uint8))


def test_a_broken_link_named_as_an_image_is_named_not_left_out(tmp_path):
    """A dangling link (or a link loop) was left out of the listing, which moved every frame
    after it by one place: frame 1 of the folder became the file after the link."""
    _frames(tmp_path, ["0.png", "2.png"])
    os.symlink(tmp_path / "gone.png", tmp_path / "1.png")
    with pytest.raises(ImageReadError, match=r"1\.png: No such file"):
        load_sequence(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = load_sequence(tmp_path, on_error="skip")
    assert seq.names == ("0.png", "2.png")
    assert [os.path.basename(p) for p, _ in seq.skipped] == ["1.png"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_named_as_an_image_is_refused_without_reading_it(tmp_path):
    _frames(tmp_path, ["0.png"])
    os.mkfifo(tmp_path / "1.png")  # opening it to read would block until a writer came
    with pytest.raises(ImageReadError, match=r"1\.png: not a regular file"):
        load_sequence(tmp_path)


def test_names_that_tie_keep_one_order_whatever_the_listing(tmp_path):
    """``img9`` and ``img09`` (and ``A``/``a``) compare equal as natural keys: the order was
    the directory listing's, which differs between machines."""
    orders = []
    for k, names in enumerate((["img9.png", "img09.png", "A.png", "a.png"],
                               ["a.png", "A.png", "img09.png", "img9.png"])):
        folder = tmp_path / str(k)
        _frames(folder, names)
        orders.append(load_sequence(folder).names)
    assert orders[0] == orders[1] == ("A.png", "a.png", "img09.png", "img9.png")


def test_digits_that_int_does_not_read_are_text(tmp_path):
    """``str.isdigit`` takes ``²``, ``int`` does not: a traceback naming no file."""
    _frames(tmp_path, ["1²2.png", "10.png", "2.png"])
    assert load_sequence(tmp_path).names == ("1²2.png", "2.png", "10.png")


def _nordland(root, summer, winter):
    for season, names in (("summer", summer), ("winter", winter)):
        _frames(root / "nordland_64x32" / season, names)


def test_a_frame_number_in_two_files_is_refused_naming_them(tmp_path):
    """``0001.png`` and ``00001.png`` are both frame 1: the sets of numbers matched, and
    summer's frame 1 was paired with winter's frame 0."""
    _nordland(tmp_path, ["00000.png", "00001.png", "0001.png"],
              ["00000.png", "000.png", "00001.png"])
    with pytest.raises(ValueError, match=r"summer holds frame 00001 in 2 files "
                                         r"\(00001\.png, 0001\.png\)"):
        load_nordland(data_home=tmp_path)
    with pytest.raises(ValueError, match=r"frame 00001 in 2 files"):
        load_nordland(data_home=tmp_path, frames=[1])
    with pytest.raises(ValueError, match=r"winter holds frame 00000 in 2 files"):
        load_nordland(data_home=tmp_path, frames=[0])


def test_frames_by_number_ignore_duplicates_they_do_not_ask_for(tmp_path):
    _nordland(tmp_path, ["00000.png", "00001.png", "0001.png", "00002.png"],
              ["00000.png", "00001.png", "00002.png"])
    data = load_nordland(data_home=tmp_path, frames=[0, 2])
    assert data["summer"].names == ("00000.png", "00002.png")


def test_a_unicode_digit_stem_is_a_stray_not_a_traceback(tmp_path):
    _nordland(tmp_path, ["00000.png", "².png"], ["00000.png"])
    with pytest.raises(ValueError, match=r"numbered frames \(NNNNN\.png\) and other images "
                                         r"\(²\.png\)"):
        load_nordland(data_home=tmp_path)


@pytest.mark.parametrize("pattern, match", [
    ("frame.png", "the same file name"),                      # every frame into one file
    ("../escaped-{:05d}.png", "not a name inside out_dir"),   # out of out_dir and its lock
    ("sub/{:05d}.png", "not a name inside out_dir"),
    ("{:05d}.txt", "not an image file OpenCV writes"),        # cv2.error from its encoder
    ("{k}.png", "one field for the frame number"),            # KeyError
    ("{}{}.png", "one field for the frame number"),           # IndexError
    (5, "pattern must be a file name"),                       # AttributeError
    (".{:05d}.png", "hidden file name"),                      # load_sequence ignores them
    ("{:x}.png", "another order than their numbers"),         # 1a.png before 2.png
    ("{:>5}.png", "another order than their numbers"),
    ("{:c}.png", "hidden file name|not a name inside"),       # frame 47 is "/"
    ("{:.4e}.png", "frames 100000 and 100001 the same"),
    ("{:05d}.png\0.jpg", "not a name inside out_dir"),
    ("x" * 300 + "{:05d}.png", "not a name inside out_dir"),  # past 255 bytes
])
def test_extract_frames_refuses_a_pattern_that_does_not_name_every_frame(tmp_path, pattern,
                                                                         match):
    with pytest.raises(ValueError, match=match):
        extract_frames(tmp_path / "none.avi", tmp_path / "out", pattern=pattern)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kwargs, match", [
    (dict(fps=None), "fps must be a positive number, got None"),
    (dict(fps="abc"), "fps must be a positive number, got 'abc'"),
    (dict(fps=True), "fps must be a positive number, got True"),
    (dict(start="1" + "0" * 400), "start must be a finite number of seconds"),
    (dict(start=True), "start must be seconds"),
])
def test_extract_frames_names_a_bad_rate_or_start(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        extract_frames(tmp_path / "none.avi", tmp_path / "out", **kwargs)


def test_extract_frames_takes_a_rate_written_as_text(tmp_path):
    with pytest.raises(FileNotFoundError, match="none.avi does not exist"):  # fps was read
        extract_frames(tmp_path / "none.avi", tmp_path / "out", fps="2")


def test_a_folder_named_as_an_image_is_named_not_left_out(tmp_path):
    _frames(tmp_path, ["0.png", "2.png"])
    (tmp_path / "1.png").mkdir()
    with pytest.raises(ImageReadError, match=r"1\.png: a folder"):
        load_sequence(tmp_path)
    os.rmdir(tmp_path / "1.png")
    os.symlink(tmp_path, tmp_path / "1.png")  # a link to a folder, as well
    with pytest.raises(ImageReadError, match=r"1\.png: a folder"):
        load_sequence(tmp_path)


def test_a_folder_named_as_a_nordland_frame_does_not_shift_the_pairs(tmp_path):
    """summer/00002.png and winter/00003.png folders: both seasons seemed to hold frames
    0-3, and summer's frame 3 was paired with winter's frame 2."""
    _nordland(tmp_path, ["00000.png", "00001.png", "00003.png"],
              ["00000.png", "00001.png", "00002.png"])
    (tmp_path / "nordland_64x32" / "summer" / "00002.png").mkdir()
    (tmp_path / "nordland_64x32" / "winter" / "00003.png").mkdir()
    with pytest.raises(ImageReadError, match=r"00002\.png: a folder"):
        load_nordland(data_home=tmp_path, check="all")
    data = load_nordland(data_home=tmp_path)  # checked when read
    assert data["summer"].names[2] == data["winter"].names[2] == "00002.png"
    with pytest.raises(ImageReadError, match=r"00002\.png: a folder"):
        data["summer"][2]


@pytest.mark.parametrize("header, match", [
    ("image,x,y,x", "names x twice"),                              # the first x was used
    ("image,x,y,latitude,longitude", "2 sets of coordinates"),     # degrees were used
    ("image,easting,northing,x,y", "2 sets of coordinates"),
    ("image,lat,lon,lng", "2 sets of coordinates"),
    ("image,image,x,y", "names image twice"),
])
def test_a_positions_header_naming_two_positions_is_refused(tmp_path, header, match):
    from spacp.datasets.benchmarks import read_positions_csv

    path = tmp_path / "positions.csv"
    path.write_text(header + "\na.png," + ",".join(["1"] * (header.count(",") - 1)) + "\n")
    with pytest.raises(ValueError, match=match):
        read_positions_csv(path)


def test_a_positions_header_of_x_y_z_is_one_position(tmp_path):
    from spacp.datasets.benchmarks import read_positions_csv

    path = tmp_path / "positions.csv"
    path.write_text("image,x,y,z\na.png,1,2,3\n")
    positions, metric = read_positions_csv(path)
    assert list(positions.values()) == [[1.0, 2.0, 3.0]] and metric == "euclidean"
    path.write_text("image,x,y,lon,lon,note,note\na.png,1,2,3,4,a,b\n")  # unused twice: kept
    positions, metric = read_positions_csv(path)
    assert list(positions.values()) == [[1.0, 2.0]] and metric == "euclidean"


@pytest.mark.parametrize("content", [b"garbage bytes, not a zip", b"PK\x03\x04truncated"])
def test_a_gt_npz_that_is_not_a_zip_is_named(tmp_path, content):
    """A truncated or corrupt GT.npz gave zipfile's BadZipFile (no path), and garbage bytes
    numpy's advice to load it with allow_pickle=True."""
    from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth

    path = tmp_path / "GT.npz"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=r"GT\.npz is not a readable \.npz file \(not a zip"):
        read_vpr_tutorial_ground_truth(path)
    np.save(tmp_path / "plain.npy", np.eye(3, dtype=bool))  # a .npy given the .npz's name
    os.replace(tmp_path / "plain.npy", path)
    with pytest.raises(ValueError, match=r"GT\.npz is not a readable \.npz file \(not a zip"):
        read_vpr_tutorial_ground_truth(path)


def test_nordland_splits_take_numpy_counts_as_integers_and_refuse_the_rest():
    from spacp.datasets import nordland_splits

    # uint8 arithmetic wrapped around: gap=range(200, 44), validation overlapping training
    s = nordland_splits(np.uint16(310), train=np.uint8(200), gap=np.uint8(100), validation=None)
    assert s.gap == range(200, 300) and s.validation == range(300, 310)
    for n_frames in (float("nan"), "3600", 3600.0, -5, True):
        with pytest.raises(ValueError, match=r"n_frames must be a non-negative integer"):
            nordland_splits(n_frames)
    for n_frames in (1000, 1100):  # 1,100: an empty validation range
        with pytest.raises(ValueError, match=r"train \+ gap = 900 \+ 200 = 1100 frames, but "
                                             rf"only {n_frames}"):
            nordland_splits(n_frames, validation=None)


def test_an_empty_float_row_of_positives_reads_as_no_positive(tmp_path):
    """``np.array([])`` is float64: a VPR-Bench file whose query has no positive written that
    way was refused; a non-empty float row still is."""
    from spacp.datasets import read_vpr_bench_ground_truth

    rows = np.empty((3, 2), dtype=object)
    for i, positives in enumerate([[0, 1], np.array([]), np.array([2])]):
        rows[i, 0], rows[i, 1] = i, positives
    np.save(tmp_path / "gt.npy", rows, allow_pickle=True)
    assert [p.tolist() for p in read_vpr_bench_ground_truth(tmp_path / "gt.npy")] == \
        [[0, 1], [], [2]]
    rows[1, 1] = np.array([1.5])
    np.save(tmp_path / "gt.npy", rows, allow_pickle=True)
    with pytest.raises(ValueError, match="dtype float64"):
        read_vpr_bench_ground_truth(tmp_path / "gt.npy")


def test_load_nordland_takes_one_condition_as_a_name_not_its_letters(tmp_path):
    _nordland(tmp_path, ["00000.png", "00001.png"], ["00000.png", "00001.png"])
    assert load_nordland(data_home=tmp_path, conditions="summer").conditions == ("summer",)
    for bad, match in [((), "one or more condition names"), (("summer", "summer"), "twice"),
                       (("summer", 3), "one or more condition names")]:
        with pytest.raises(ValueError, match=match):
            load_nordland(data_home=tmp_path, conditions=bad)


def test_one_folder_as_database_and_queries_reads_its_positions_once_for_each(tmp_path):
    """A self-match evaluation: the rows were taken by the database and the queries then had
    none ("has no position for 3 query image(s)")."""
    from spacp.datasets import load_with_positions

    _frames(tmp_path / "db", ["0.png", "1.png", "2.png"])
    (tmp_path / "positions.csv").write_text("image,x,y\ndb/0.png,0,0\ndb/1.png,10,0\n"
                                            "db/2.png,20,0\n")
    *_, gt = load_with_positions(tmp_path / "db", tmp_path / "db",
                                 tmp_path / "positions.csv", 5)
    assert [gt.positives(q).tolist() for q in range(3)] == [[0], [1], [2]]


def test_positions_ground_truth_names_what_it_takes(tmp_path):
    from spacp.datasets.benchmarks import positions_ground_truth

    with pytest.raises(TypeError, match="database must be a folder loaded with"):
        positions_ground_truth(str(tmp_path), str(tmp_path), tmp_path / "p.csv", 5)


def test_extract_frames_past_the_end_of_the_video_says_so_and_writes_nothing(tmp_path):
    import cv2

    writer = cv2.VideoWriter(str(tmp_path / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10,
                             (32, 24))
    for i in range(30):
        writer.write(np.full((24, 32, 3), 8 * i, np.uint8))
    writer.release()
    with pytest.raises(ValueError, match=r"start=100 s is past the end of .*v\.avi \(30 "
                                         r"frames at 10 fps, 3 s\)"):
        extract_frames(tmp_path / "v.avi", tmp_path / "out", start=100, size=None)
    assert not (tmp_path / "out").exists()
    assert extract_frames(tmp_path / "v.avi", tmp_path / "none", duration=0, size=None) == []


def test_a_data_home_of_an_unknown_users_home_is_named(monkeypatch):
    from spacp.datasets import data_home

    with pytest.raises(FileNotFoundError, match=r"~nosuchuser-spacp/x: its ~ names no user"):
        data_home("~nosuchuser-spacp/x")
    monkeypatch.setenv("SPACP_DATA", "~nosuchuser-spacp/y")
    with pytest.raises(FileNotFoundError, match=r"\(\$SPACP_DATA\): its ~ names no user"):
        data_home()


# -- model files (the same round): what a file that loads could still do -----------------

@pytest.fixture(scope="module")
def acp_file(tmp_path_factory):
    import spacp
    from spacp.datasets import make_route

    route = make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                       random_state=0)
    acp = spacp.AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=8).fit(
        list(route["summer"]), list(route["winter"]))
    return spacp.save(acp, tmp_path_factory.mktemp("m") / "m.spacp"), list(route["summer"])


def _tampered(acp_file, tmp_path, edit):
    from test_model_format import tampered

    return tampered(acp_file[0], tmp_path / "t.spacp", edit)


def test_a_dictionary_row_of_stored_zeros_is_refused(acp_file, tmp_path):
    """A seen source word whose stored counts are all 0 translated into nothing: 75 % of
    the pixels of a prediction came out black."""
    import spacp
    from spacp.persistence import ModelFileError

    def edit(manifest, arrays):
        arrays["model.dictionary_.counts_.data.npy"][:] = 0

    with pytest.raises(ModelFileError, match=r"counts_ holds counts of 0 or below"):
        spacp.load(_tampered(acp_file, tmp_path, edit))


@pytest.mark.parametrize("member, value", [
    ("model.vocabulary_source_.word_patches_.npy", 1e30),
    ("model.vocabulary_target_.word_patches_.npy", -1.0),
    ("model.aligned_patches_.npy", 3.0e38),
])
def test_patches_outside_0_1_are_refused(acp_file, tmp_path, member, value):
    """Patches are means of pixels in [0, 1]; 1e30 painted saturated superpixels."""
    import spacp
    from spacp.persistence import ModelFileError

    def edit(manifest, arrays):
        arrays[member].flat[5] = value

    with pytest.raises(ModelFileError, match=r"values outside \[0, 1\]"):
        spacp.load(_tampered(acp_file, tmp_path, edit))


def test_a_models_n_jobs_never_asks_for_more_workers_than_cores_or_images(acp_file):
    """A file's n_jobs=400000 started a loky pool of 400,000 workers before the first
    image; the workers are now at most the images, and on this machine its cores."""
    import joblib

    import spacp
    from spacp._parallel import _workers, n_threads

    assert _workers(400_000, 2) == min(2, joblib.cpu_count())
    assert _workers(400_000, 10**6) == joblib.cpu_count()
    assert _workers(-1, 5) == -1 and _workers(None, 5) is None
    assert n_threads(400_000) == joblib.cpu_count()
    acp = spacp.load(acp_file[0]).set_params(n_jobs=400_000)
    frames = acp_file[1][:2]
    expected = spacp.load(acp_file[0]).predict(frames)
    for got, want in zip(acp.predict(frames), expected):
        np.testing.assert_array_equal(got, want)


def test_a_shortened_archive_is_a_model_file_error_not_a_struct_error(acp_file, tmp_path):
    """Bytes cut before the ZIP directory made zipfile's offsets negative: struct.error
    (not a ValueError) escaped the loader."""
    import spacp
    from spacp import _model_format as fmt
    from spacp.persistence import ModelFileError

    data = acp_file[0].read_bytes()
    end = data.rindex(b"PK\x01\x02", 0, data.rindex(b"PK\x05\x06"))
    first = data.index(b"PK\x01\x02")  # the directory's first entry
    for cut in (1, 16, 29):
        path = tmp_path / f"cut{cut}.spacp"
        path.write_bytes(data[:first - cut] + data[first:])
        with open(path, "r+b") as fh:
            fmt.seal(fh)
        with pytest.raises(ModelFileError):
            spacp.load(path)
    assert end >= first


def test_fabmap_tree_probabilities_are_checked_at_load(tmp_path):
    """A Chow-Liu tree's NaN (or 7) probabilities loaded, and every query scored NaN."""
    from test_model_format import tampered

    import spacp
    from spacp.persistence import ModelFileError
    from spacp.place_recognition import FabMap

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(6)]
    path = spacp.save(FabMap(n_words=8, random_state=0).fit(frames), tmp_path / "f.spacp")
    for value in (np.nan, 7.0):
        def edit(manifest, arrays, value=value):
            key = next(k for k in arrays if k.endswith("tree_.marginal_.npy"))
            arrays[key][0] = value

        with pytest.raises(ModelFileError, match=r"marginal_ holds values that are not "
                                                 r"probabilities"):
            spacp.load(tampered(path, tmp_path / "t.spacp", edit))


def test_an_online_map_whose_parameters_ask_for_huge_rings_is_refused(tmp_path):
    """A 4.8 KB file of vmax=2e6 (or ds=40000) made load allocate 0.6-15 GB for its
    stream's rings; they are counted first (as reset makes them) and refused past 1 GiB or
    16 times the map's features, at fit as at load."""
    import json

    from test_model_format import read_raw, write_raw

    import spacp
    from spacp.persistence import ModelFileError
    from spacp.place_recognition import OnlineSeqSLAM

    db = list(np.random.default_rng(0).integers(0, 256, (30, 32, 64), dtype=np.uint8))
    for kw in ({}, {"ds": 3}, {"ds": 7, "vmin": 0.5, "vmax": 2.5},
               {"enhance": "both", "contrast_window": 15}, {"enhance": "queries", "ds": 6}):
        m = OnlineSeqSLAM(**kw).fit(db)
        assert m._stream_bytes() == m.stream_nbytes(), kw  # the count is reset's
    path = spacp.save(OnlineSeqSLAM(ds=4).fit(db), tmp_path / "o.spacp")
    with pytest.raises(ValueError, match=r"MB of stream buffers for a map of 30 frames"):
        OnlineSeqSLAM(ds=40000, vmin=1.0, vmax=1.0).fit(db)
    with pytest.raises(ValueError, match=r"15,268 MB of stream buffers for a map of 30"):
        OnlineSeqSLAM(ds=1000, vmax=1000).fit(db)  # counted before they are made
    for name, value in (("ds", 40000), ("vmax", 1e8)):  # vmax past MAX_VELOCITY too
        manifest, arrays = read_raw(path)
        text = json.dumps(manifest)
        params = manifest["model"]["params"]
        params[name] = value
        assert json.dumps(manifest) != text
        bad = write_raw(tmp_path / f"{name}.spacp", manifest, arrays)
        with pytest.raises(ModelFileError, match=r"MB of stream buffers for a map of 30 "
                                                 r"frames|'vmax' parameter"):
            spacp.load(bad)
    assert spacp.load(path).stream_nbytes() > 0


def test_loading_a_broken_link_or_a_loop_of_links_says_so(tmp_path):
    import spacp

    os.symlink(tmp_path / "gone.spacp", tmp_path / "broken.spacp")
    os.symlink(tmp_path / "loop.spacp", tmp_path / "loop.spacp")
    for name in ("broken.spacp", "loop.spacp"):
        with pytest.raises(FileNotFoundError, match=rf"{name} is a link to .*which does not "
                                                    r"lead to a file"):
            spacp.load(tmp_path / name)
    with pytest.raises(FileNotFoundError, match=r"none.spacp does not exist"):
        spacp.load(tmp_path / "none.spacp")


def test_seqslam_trajectory_offsets_are_counted_before_they_are_made():
    """vmax=1e9 (or ds=10**6) asked numpy for 30 GiB (2.9 TiB) at predict; OpenSeqSLAM's
    own set is 5 velocities of 11 frames."""
    from spacp.place_recognition.seqslam import velocity_offsets

    assert velocity_offsets(10)[2].shape == (5, 11)
    for kw in ({"ds": 1000, "vmax": 1000}, {"ds": 10**6}):
        with pytest.raises(ValueError, match=r"GiB of trajectory offsets, past the 1 GiB"):
            velocity_offsets(**kw)


def test_a_refused_refit_leaves_no_stream_over_the_old_map():
    """fit replaces the map, then its reset refuses the parameters: the old map's rings
    stayed, and after setting the parameters back update() went on over the old map."""
    from spacp.place_recognition import OnlineSeqSLAM

    rng = np.random.default_rng(1)
    old, new = (list(rng.integers(0, 256, (n, 32, 64), dtype=np.uint8)) for n in (30, 40))
    online = OnlineSeqSLAM(ds=4).fit(old)
    with pytest.raises(ValueError, match="stream buffers"):
        online.set_params(ds=40000, vmin=1.0, vmax=1.0).fit(new)
    online.set_params(ds=4, vmin=0.8, vmax=1.2)
    online.update(new[0])
    assert len(online._db) == len(new) == online.n_database_


def test_a_cluster_backend_subclassing_a_local_one_is_not_capped_at_this_machines_cores():
    """Ray's joblib backend subclasses the multiprocessing one; its workers are a
    cluster's."""
    import joblib
    from joblib._parallel_backends import MultiprocessingBackend

    from spacp._parallel import _workers

    class ClusterBackend(MultiprocessingBackend):
        pass

    joblib.register_parallel_backend("spacp-test-cluster", ClusterBackend)
    with joblib.parallel_config(backend="spacp-test-cluster"):
        assert _workers(64, 100) == 64
    with joblib.parallel_config(backend="threading"):
        assert _workers(64, 100) == min(64, joblib.cpu_count())


def test_fabmap_counts_what_its_parameters_would_allocate_first():
    """A model file's (or a user's) image_width=100000 failed deep inside OpenCV (5.6 GB),
    n_samples=10**10 asked numpy for 75 GiB."""
    from spacp.place_recognition import FabMap

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(6)]
    fab = FabMap(n_words=8, random_state=0).fit(frames)
    with pytest.raises(ValueError, match=r"image 0 resized to image_width=100000 is "
                                         r"100000x75000 pixels"):
        fab.set_params(image_width=100000).predict(frames[:2])
    fab.set_params(image_width=320, new_place="sampled", n_samples=10**10)
    with pytest.raises(ValueError, match=r"n_samples=10000000000 of \d+ words would take "
                                         r"[\d,.]+ GiB"):
        fab.predict(frames[:2])
    fab.set_params(n_samples=50).predict(frames[:2])
