import os

import cv2
import numpy as np
import pytest

from spacp.datasets import data_home, extract_frames, load_sequence, nordland_splits

W, H = 64, 48


def _encode(j):
    """A frame showing the number j as 16 black/white squares (robust to MJPG)."""
    img = np.zeros((H, W, 3), np.uint8)
    for bit in range(16):
        if (j >> bit) & 1:
            r, c = divmod(bit, 8)
            img[r * 8:(r + 1) * 8, c * 8:(c + 1) * 8] = 255
    img[16:] = (j * 3) % 256
    return img


def _decode(img):
    grey = img.mean(axis=2)
    value = 0
    for bit in range(16):
        r, c = divmod(bit, 8)
        if grey[r * 8 + 2:(r + 1) * 8 - 2, c * 8 + 2:(c + 1) * 8 - 2].mean() > 127:
            value |= 1 << bit
    return value


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "season.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (W, H))
    assert writer.isOpened()
    for j in range(250):  # 10 s at 25 fps
        writer.write(cv2.cvtColor(_encode(j), cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_frames_by_timestamp(video, tmp_path):
    files = extract_frames(video, tmp_path, fps=2, start="00:00:01.5", duration=3, size=None)
    assert [f.name for f in files] == [f"image-{k:05d}.png" for k in range(1, 7)]
    got = [_decode(img) for img in load_sequence(tmp_path)]
    # frame k is the source frame nearest to 1.5 + k / 2 seconds, at 25 fps
    assert got == [int(np.floor((1.5 + k / 2) * 25 + 0.5)) for k in range(6)]  # ties: later


def test_low_rate_whole_video_and_resize(video, tmp_path):
    files = extract_frames(video, tmp_path, fps=0.5, size="32x24")
    assert len(files) == 5  # 0, 2, 4, 6, 8 s of a 10 s video
    seq = load_sequence(tmp_path)
    assert seq.image_shape == (24, 32, 3)


def test_rerun_skips_and_resumes(video, tmp_path):
    files = extract_frames(video, tmp_path, fps=5, duration=2, size=None)
    assert len(files) == 10
    mtimes = {f: f.stat().st_mtime_ns for f in files}
    os.utime(files[0], ns=(1, 1))
    files[4].unlink()  # as if interrupted mid-way
    files[9].unlink()
    again = extract_frames(video, tmp_path, fps=5, duration=2, size=None)
    assert again == files
    assert files[0].stat().st_mtime_ns == 1  # untouched: not rewritten
    assert all(files[k].stat().st_mtime_ns == mtimes[files[k]] for k in (1, 2, 3, 5))
    assert _decode(load_sequence(tmp_path)[4]) == 20 and _decode(load_sequence(tmp_path)[9]) == 45
    # no temporary files: only the record of what made the frames
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [".spacp-frames.json"]


def test_seeking_gives_the_same_frames(video, tmp_path, monkeypatch):
    from spacp.datasets import nordland

    a = extract_frames(video, tmp_path / "a", fps=1, start=3, size=None)
    monkeypatch.setattr(nordland, "_SEEK_GAP", 0)  # seek to every frame
    b = extract_frames(video, tmp_path / "b", fps=1, start=3, size=None)
    assert [_decode(x) for x in load_sequence(tmp_path / "a")] == \
        [_decode(x) for x in load_sequence(tmp_path / "b")] == [75, 100, 125, 150, 175, 200, 225]
    assert len(a) == len(b)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(fps=0), ValueError, "fps"),
        (dict(start="1:xx"), ValueError, "start"),
        (dict(duration=-2), ValueError, "duration"),
        (dict(size="big"), ValueError, "size"),
    ],
)
def test_bad_arguments(video, tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        extract_frames(video, tmp_path, **kwargs)


def test_unreadable_video(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        extract_frames(tmp_path / "none.avi", tmp_path / "out")
    (tmp_path / "bad.avi").write_bytes(b"not a video at all")
    with pytest.raises(ValueError, match="bad.avi"):
        extract_frames(tmp_path / "bad.avi", tmp_path / "out")


def test_splits():
    s = nordland_splits()
    assert (s.train, s.gap, s.validation) == (range(0, 900), range(900, 1100), range(1100, 3800))
    assert nordland_splits(3600, validation=None).validation == range(1100, 3600)
    with pytest.raises(ValueError, match="3800 frames, but only 3600"):
        nordland_splits(3600)
    with pytest.raises(ValueError, match="needs n_frames"):
        nordland_splits(validation=None)
    with pytest.raises(ValueError, match="train"):
        nordland_splits(train=-1)


def test_data_home(tmp_path, monkeypatch):
    from spacp.datasets import _fetch

    monkeypatch.delenv("SPACP_DATA", raising=False)
    # without SPACP_DATA the cache folder (spacp fetch nordland's) is tried: none here
    monkeypatch.setattr(_fetch, "cache_folder", lambda: tmp_path / "no-cache")
    with pytest.raises(FileNotFoundError, match="SPACP_DATA"):
        data_home()
    monkeypatch.setenv("SPACP_DATA", str(tmp_path))
    assert data_home() == tmp_path
    assert data_home(tmp_path / ".." / tmp_path.name).resolve() == tmp_path.resolve()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        data_home(tmp_path / "missing")
