"""Hostile-user round on issue 21's own mechanisms: the folder lock, the manifests, the
pixel limit and the image headers. Each test failed before its fix."""

import json
import os
import struct
import zlib

import cv2
import numpy as np
import pytest

from spacp._io import ImageReadError, decode_image, folder_lock, image_header_size
from spacp._provenance import OutputRecord
from spacp.cli import main

# --- the lock file -------------------------------------------------------------------------

def test_a_lock_that_is_a_symlink_is_refused_and_nothing_is_written_through_it(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    dangling = tmp_path / "created-outside.txt"
    for name, target in [("a", outside), ("b", dangling)]:
        folder = tmp_path / name
        folder.mkdir()
        (folder / ".spacp-lock").symlink_to(target)
        with pytest.raises(ValueError, match=r"\.spacp-lock, which is a symbolic link"), \
                folder_lock(folder, "OUT_DIR"):
            pass
        assert (folder / ".spacp-lock").is_symlink()  # the user's link is left
    assert outside.read_text() == "precious"  # was truncated to the process id
    assert not dangling.exists()  # was created outside the folder


def test_a_lock_that_is_a_folder_or_a_fifo_is_named(tmp_path):
    (tmp_path / "a" / ".spacp-lock").mkdir(parents=True)
    with pytest.raises(ValueError, match="which is a folder"), folder_lock(tmp_path / "a"):
        pass
    assert (tmp_path / "a" / ".spacp-lock").is_dir()
    (tmp_path / "b").mkdir()
    os.mkfifo(tmp_path / "b" / ".spacp-lock")
    with pytest.raises(ValueError, match="not an ordinary file"), \
            folder_lock(tmp_path / "b"):  # (did not hang)
        pass


def test_a_stale_read_only_lock_file_does_not_block(tmp_path):
    # (as root, which the test machine is, this passed before too; as a user, the lock
    # file was opened for writing only, and a read-only one failed with "Permission denied")
    lock = tmp_path / ".spacp-lock"
    lock.write_text("999999")
    lock.chmod(0o444)
    with folder_lock(tmp_path):
        pass
    assert not lock.exists()


# --- manifests -----------------------------------------------------------------------------

def test_a_manifest_nested_too_deeply_is_a_clear_error(tmp_path):
    (tmp_path / "m.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="not a readable spacp frame manifest"):  # was
        OutputRecord(tmp_path, "m.json", {}, "frame")                       # RecursionError


@pytest.mark.parametrize("kind", ["folder", "symlink"])
def test_a_manifest_that_is_not_a_file_is_named(tmp_path, kind):
    outside = tmp_path / "outside.json"
    outside.write_text(json.dumps({"outputs": {}}))
    (tmp_path / "out").mkdir()
    path = tmp_path / "out" / "m.json"
    path.mkdir() if kind == "folder" else path.symlink_to(outside)
    with pytest.raises(ValueError, match="is not a spacp frame manifest"):  # was: silently
        OutputRecord(tmp_path / "out", "m.json", {}, "frame")  # no manifest / the outside one


def test_a_folder_in_place_of_an_output_fails_before_anything_is_written(tmp_path, capsys):
    # (predict --overwrite wrote three images, then failed at the folder 00003.png)
    (tmp_path / "r" / "summer" / "00001.png").mkdir(parents=True)
    assert main(["route", "--out", str(tmp_path / "r"), "--n-frames", "3", "--size", "16x16",
                 "--conditions", "summer", "--quiet"]) == 2
    assert "00001.png is a folder where spacp is to write a file" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "r" / "summer").iterdir()) == ["00001.png"]


# --- the pixel limit -----------------------------------------------------------------------

def test_the_limit_message_counts_pixels_when_small(tmp_path, monkeypatch):
    _, data = cv2.imencode(".png", np.zeros((32, 48, 3), np.uint8))
    (tmp_path / "a.png").write_bytes(data.tobytes())
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "12")
    with pytest.raises(ImageReadError, match=r"48x32 pixels \(1536 pixels\), above the limit "
                                             r"of 12 pixels"):  # was "(0 megapixels)"
        decode_image(tmp_path / "a.png")
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "1e9")
    with pytest.raises(ValueError, match="whole number of pixels written in digits"):
        decode_image(tmp_path / "a.png")


# --- headers -------------------------------------------------------------------------------

def _chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _gif(w, h):
    return (b"GIF89a" + struct.pack("<HH", w, h) + b"\x80\0\0" + b"\0\0\0\xff\xff\xff" + b","
            + struct.pack("<HHHH", 0, 0, w, h) + b"\0" + b"\x02\x02\x44\x01\0" + b";")


def _tiff(w, h):
    entries = [(256, 4, w), (257, 4, h), (258, 3, 8), (259, 3, 1), (262, 3, 1),
               (273, 4, 122), (277, 3, 1), (278, 4, h), (279, 4, w * h)]
    ifd = struct.pack("<H", len(entries)) + b"".join(
        struct.pack("<HHII", t, k, 1, v) if k == 4 else struct.pack("<HHIHH", t, k, 1, v, 0)
        for t, k, v in entries) + b"\0\0\0\0"
    return b"II*\0" + struct.pack("<I", 8) + ifd + b"\0" * 64


def _jpeg_after_padding(w, h):
    """A JPEG whose frame header follows 1.3 MB of application segments."""
    _, data = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(data.tobytes())
    i = 2
    while data[i + 1] not in (0xC0, 0xC2):
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    data[i + 5:i + 9] = h.to_bytes(2, "big") + w.to_bytes(2, "big")
    pad = (b"\xff\xe1" + (65533).to_bytes(2, "big") + b"\0" * 65531) * 20
    return bytes(data[:2]) + pad + bytes(data[2:])


@pytest.mark.parametrize("name,data", [
    ("bomb.gif", _gif(30000, 30000)),  # was decoded: 7 GB, 9 s
    ("bomb.tif", _tiff(30000, 30000)),
    ("bomb.jpg", _jpeg_after_padding(30000, 30000)),  # was decoded: 2.7 GB, 22 s
], ids=["gif", "tiff", "jpeg-frame-header-after-1MB"])
def test_odd_formats_declaring_a_huge_image_are_refused_before_decoding(tmp_path, monkeypatch,
                                                                       name, data):
    monkeypatch.setenv("SPACP_MAX_IMAGE_PIXELS", "1000000")
    (tmp_path / name).write_bytes(data)
    with pytest.raises(ImageReadError, match=r"30000x30000 pixels \(900 megapixels\)"):
        decode_image(tmp_path / name)


def test_header_sizes_of_real_files_and_of_a_png_without_ihdr_first():
    for ext in (".png", ".jpg", ".bmp", ".webp", ".ppm", ".tif"):
        _, data = cv2.imencode(ext, np.zeros((13, 21, 3), np.uint8))
        assert image_header_size(data) == (21, 13), ext
        assert image_header_size(data.tobytes()) == (21, 13), ext
    _, data = cv2.imencode(".jpg", np.zeros((13, 21, 3), np.uint8),
                            [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    assert image_header_size(data) == (21, 13)
    assert image_header_size(_gif(5, 7)) == (5, 7)
    # IHDR after another chunk: not a PNG (the decoder refuses it); its bytes are no size
    late = (b"\x89PNG\r\n\x1a\n" + _chunk(b"tEXt", b"a\0b")
            + _chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 4, 8, 0, 0, 0, 0)))
    assert image_header_size(late) is None  # was (1627415260, 1235368704)


def test_a_hand_edited_frame_record_deletes_no_users_file(tmp_path, capsys):
    """A pending entry of another route naming a user's file made the rerun delete it."""
    args = ["route", "--out", str(tmp_path), "--n-frames", "3", "--size", "16x16",
            "--conditions", "summer", "--quiet"]
    assert main(args) == 0
    notes = tmp_path / "summer" / "notes.png"
    notes.write_text("the user's")
    manifest = tmp_path / "summer" / ".spacp-frames.json"
    content = json.loads(manifest.read_text())
    content["route_seed"] = 99  # "another route"
    content["outputs"]["notes.png"] = {"replaces": None}  # "about to be written"
    manifest.write_text(json.dumps(content))
    assert main(args) == 0
    assert notes.read_text() == "the user's"


def test_running_out_of_memory_is_a_message_not_a_traceback(tmp_path, monkeypatch, capsys):
    # with SPACP_MAX_IMAGE_PIXELS raised, route --size 60000x60000 ended in numpy's
    # _ArrayMemoryError traceback
    import spacp.datasets

    def no_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 3.35 GiB")

    monkeypatch.setattr(spacp.datasets, "make_route", no_memory)
    assert main(["route", "--out", str(tmp_path / "r"), "--n-frames", "2", "--size", "16x16",
                 "--conditions", "summer", "--quiet"]) == 2
    assert "out of memory; use smaller images (--size)" in capsys.readouterr().err
