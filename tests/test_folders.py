import pickle

import cv2
import numpy as np
import pytest

from spacp._io import ImageReadError, write_image
from spacp.datasets import ImageSequence, load_aligned, load_sequence


def _write(folder, names, shape=(6, 8, 3), value=None):
    for k, name in enumerate(names):
        write_image(folder / name, np.full(shape, k if value is None else value, np.uint8))


def test_natural_order_and_lazy_slices(tmp_path):
    names = ["img10.png", "img2.png", "img1.png", ".hidden.png", "notes.txt"]
    _write(tmp_path, names[:3])
    (tmp_path / ".hidden.png").write_bytes(b"x")
    (tmp_path / "notes.txt").write_text("not an image")
    seq = load_sequence(tmp_path)
    assert seq.names == ("img1.png", "img2.png", "img10.png")
    assert [int(f[0, 0, 0]) for f in seq] == [2, 1, 0]
    sub = seq[::-1]
    assert isinstance(sub, ImageSequence) and sub.names[0] == "img10.png"
    assert seq[[0, 2]].names == ("img1.png", "img10.png")
    assert seq[-1][0, 0, 0] == 0
    with pytest.raises(IndexError):
        seq[3]


def test_sequence_pickles_and_loads_on_access(tmp_path):
    _write(tmp_path, [f"{i:05d}.png" for i in range(4)])
    seq = load_sequence(tmp_path)
    clone = pickle.loads(pickle.dumps(seq))
    # loads on access: a file replaced after loading the sequence is read anew
    write_image(tmp_path / "00002.png", np.full((6, 8, 3), 99, np.uint8))
    assert clone[2][0, 0, 0] == 99


def test_grey_promoted_with_one_note(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i}.png"), np.full((5, 7), 40 + i, np.uint8))
    with pytest.warns(UserWarning, match="grey image promoted to RGB") as record:
        seq = load_sequence(tmp_path)
    assert len([w for w in record if "grey" in str(w.message)]) == 1
    frame = seq[1]
    assert frame.shape == (5, 7, 3) and (frame == 41).all()


def test_rgb_order_kept(tmp_path):
    img = np.zeros((4, 4, 3), np.uint8)
    img[..., 0] = 200  # red
    write_image(tmp_path / "a.png", img)
    assert tuple(load_sequence(tmp_path)[0][0, 0]) == (200, 0, 0)


def test_sixteen_bit_and_alpha(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.full((4, 4, 3), 65535, np.uint16))
    with pytest.warns(UserWarning, match="16-bit"):
        assert load_sequence(tmp_path)[0].max() == 255
    cv2.imwrite(str(tmp_path / "a.png"), np.full((4, 4, 4), 9, np.uint8))
    with pytest.warns(UserWarning, match="alpha"):
        assert load_sequence(tmp_path)[0].shape == (4, 4, 3)


def test_size_mismatch_names_the_file(tmp_path):
    _write(tmp_path, ["00000.png", "00001.png"])
    write_image(tmp_path / "00002.png", np.zeros((9, 8, 3), np.uint8))
    with pytest.raises(ValueError, match=r"00002\.png is 8x9 pixels"):
        load_sequence(tmp_path)
    # with check="first" the error comes when the frame is loaded, still naming it
    seq = load_sequence(tmp_path, check="first")
    seq[1]
    with pytest.raises(ValueError, match=r"00002\.png"):
        seq[2]


def test_corrupt_and_truncated_files_are_named(tmp_path):
    _write(tmp_path, ["00000.png", "00001.png"])
    data = (tmp_path / "00001.png").read_bytes()
    (tmp_path / "00001.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageReadError, match=r"00001\.png"):
        load_sequence(tmp_path)
    (tmp_path / "00001.png").write_bytes(b"garbage")
    with pytest.raises(ImageReadError, match=r"00001\.png.*corrupt"):
        load_sequence(tmp_path)


def test_missing_and_empty_folders(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_sequence(tmp_path / "nope")
    with pytest.raises(ValueError, match="holds no images"):
        load_sequence(tmp_path)
    with pytest.raises(ValueError, match="check"):
        load_sequence(tmp_path, check="some")


def test_load_aligned_checks_counts_and_sizes(tmp_path):
    _write(tmp_path / "summer", ["0.png", "1.png", "2.png"])
    _write(tmp_path / "winter", ["0.png", "1.png"])
    with pytest.raises(ValueError, match=r"summer: 3 .*winter: 2"):
        load_aligned({"summer": tmp_path / "summer", "winter": tmp_path / "winter"})
    _write(tmp_path / "winter", ["2.png"])
    data = load_aligned({"summer": tmp_path / "summer", "winter": tmp_path / "winter"})
    assert data.conditions == ("summer", "winter") and data.n_frames == 3
    _write(tmp_path / "fall", ["0.png", "1.png", "2.png"], shape=(7, 8, 3))
    with pytest.raises(ValueError, match="same image size"):
        load_aligned({"summer": tmp_path / "summer", "fall": tmp_path / "fall"})
    with pytest.raises(ValueError, match="non-empty mapping"):
        load_aligned([tmp_path / "summer"])


def test_real_nordland_frames(nordland_small):
    assert nordland_small.conditions == ("summer", "winter")
    assert nordland_small.n_frames == 1783
    frame = nordland_small["winter"][0]
    assert frame.shape == (32, 64, 3) and frame.dtype == np.uint8
    assert nordland_small["summer"].names[0] == "00017.png"
    # frames are loaded on access: a slice is cheap and lazy
    part = nordland_small.subset(slice(100, 110))
    assert part.n_frames == 10 and part["summer"].names[0] == nordland_small["summer"].names[100]


def test_real_large_frames(nordland_large):
    assert nordland_large.image_shape == (480, 854, 3)
    assert nordland_large.n_frames == 20


def _folder_with_bad_files(root, n=6):
    from spacp._io import write_image

    for i in range(n):
        write_image(root / f"{i:05d}.png", np.full((8, 10, 3), 10 * i, np.uint8))
    good = (root / "00002.png").read_bytes()
    (root / "00002.png").write_bytes(good[: len(good) // 2])  # truncated
    (root / "00004.png").write_bytes(b"this is not a png")     # corrupt
    return root


def test_corrupt_files_are_named_or_skipped(tmp_path):
    from spacp.datasets import load_sequence

    folder = _folder_with_bad_files(tmp_path / "a")
    with pytest.raises(ValueError, match="00002.png"):
        load_sequence(folder)
    with pytest.warns(UserWarning) as caught:
        seq = load_sequence(folder, on_error="skip")
    assert [str(w.message).split(":")[0].rsplit("/", 1)[-1] for w in caught] == [
        "00002.png", "00004.png"]
    assert seq.names == ("00000.png", "00001.png", "00003.png", "00005.png")
    assert [p.rsplit("/", 1)[-1] for p, _ in seq.skipped] == ["00002.png", "00004.png"]
    assert int(seq[2][0, 0, 0]) == 30
    # lazily checked: the error names the file when the frame is used
    lazy = load_sequence(folder, check="first")
    with pytest.raises(ValueError, match="00004.png"):
        lazy[4]


def test_aligned_skip_drops_the_frame_everywhere(tmp_path):
    from spacp._io import write_image
    from spacp.datasets import load_aligned

    _folder_with_bad_files(tmp_path / "summer")
    for i in range(6):
        write_image(tmp_path / "winter" / f"{i:05d}.png", np.full((8, 10, 3), i, np.uint8))
    with pytest.warns(UserWarning):
        d = load_aligned(tmp_path, on_error="skip")
    assert d.n_frames == 4 and d["winter"].names == d["summer"].names
    assert any("another condition" in r for _, r in d["winter"].skipped)
    with pytest.raises(ValueError, match="00002.png"):
        load_aligned(tmp_path)


def test_predictor_names_a_corrupt_frame_found_late(tmp_path):
    from spacp import AppearanceChangePredictor
    from spacp.datasets import load_sequence

    seq = load_sequence(_folder_with_bad_files(tmp_path / "a"), check="first")
    acp = AppearanceChangePredictor().set_params(segmenter__n_segments=4,
                                                 vocabulary__n_words=2)
    with pytest.raises(ValueError, match="00002.png"):
        acp.fit(seq, seq)
