"""Reading and writing images and files: atomic writes, errors that name the file."""

import contextlib
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


class ImageReadError(ValueError):
    """An image file could not be read (missing, truncated, corrupt or of an unknown kind)."""


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    A reader never sees a half-written file: either the old one, or the complete new one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(path, data):
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def write_image(path, image):
    """Write a uint8 (or uint16) RGB or grey image atomically; the suffix chooses the format."""
    path = Path(path)
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as {path.suffix!r}")
    write_bytes_atomic(path, buf.tobytes())


def decode_image(path):
    """Decode an image file to uint8 RGB ``(H, W, 3)``; also return what was converted.

    Returns
    -------
    image : ndarray of uint8, shape (H, W, 3)
    notes : tuple of str
        Any of ``"grey"`` (promoted to RGB), ``"alpha"`` (alpha dropped) and ``"16-bit"``
        (scaled to 8 bits).

    Raises
    ------
    ImageReadError
        Naming the file, if it is missing, truncated, corrupt or not an image.
    """
    path = Path(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise ImageReadError(f"cannot read image file {path}: {exc.strerror or exc}") from None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise ImageReadError(f"cannot decode image file {path}: truncated, corrupt or not an image")
    notes = []
    if image.dtype == np.uint16:
        image = ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
        notes.append("16-bit")
    elif image.dtype != np.uint8:
        raise ImageReadError(f"image file {path} has unsupported pixel type {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
        notes.append("alpha")
    if image.ndim == 2 or image.shape[2] == 1:
        image = np.repeat(image.reshape(image.shape[0], image.shape[1], 1), 3, axis=2)
        notes.append("grey")
    else:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image, tuple(notes)


#: what decode_image converted, in words for warnings
_NOTES = {
    "grey": "grey image promoted to RGB",
    "alpha": "alpha channel ignored",
    "16-bit": "16-bit image scaled to 8 bits",
}
