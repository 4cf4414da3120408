"""Reading and writing images and files: atomic writes, errors that name the file."""

import contextlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ._pixels import to_uint8

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


class ImageReadError(ValueError):
    """An image file could not be read (missing, truncated, corrupt or of an unknown kind)."""


#: spacp's temporary files: ``.spacp-tmp-`` + mkstemp's 8 random characters + ``-NAME.tmp``
_TMP_PREFIX, _TMP_SUFFIX = ".spacp-tmp-", ".tmp"
_TMP_PATTERN = re.compile(r"^\.spacp-tmp-[a-z0-9_]{8}-.+\.tmp$")


def _file_in_the_way(path):
    """The nearest existing ancestor of ``path`` if it is a file (so nothing can be created
    below it), else None."""
    for parent in Path(path).parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def check_file_path(path):
    """A clear error, naming the path, when ``path`` cannot be written as a file: it is a
    folder, or an ancestor is a file."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder; expected a file path to write")
    blocker = _file_in_the_way(path)
    if blocker is not None:
        raise ValueError(f"cannot write {path}: {blocker} is a file, not a folder")


def check_folder_path(path, what="folder"):
    """A clear error, naming the path, when ``path`` cannot be a folder: it is a file, or an
    ancestor is a file."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a folder")
    blocker = _file_in_the_way(path)
    if blocker is not None:
        raise ValueError(f"{what} {path}: {blocker} is a file, not a folder")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    A reader never sees a half-written file: either the old one, or the complete new one.
    The temporary file is named ``.spacp-tmp-XXXXXXXX-NAME.tmp``, so that
    :func:`remove_stale_temporaries` can find spacp's own (and nobody else's).
    """
    path = Path(path)
    check_file_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=f"-{path.name}{_TMP_SUFFIX}",
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes 0600 files; a written file gets what the umask gives an ordinary one
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask():
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def remove_stale_temporaries(folder):
    """Delete the temporary files that an interrupted atomic write of spacp left in
    ``folder`` (only names of :func:`atomic_path`'s form); returns how many."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    removed = 0
    for entry in folder.iterdir():
        if _TMP_PATTERN.match(entry.name) and entry.is_file():
            with contextlib.suppress(FileNotFoundError):
                entry.unlink()
                removed += 1
    return removed


#: the file that marks a folder as spacp's own cache
CACHE_MARK = ".spacp-cache.json"


def claim_cache_folder(path):
    """Make ``path`` a cache folder of spacp's, or refuse: returns the folder.

    A missing folder is created and marked as created by spacp; an empty one is marked as
    used by spacp; one that carries spacp's mark already (an interrupted run) is reused.
    A non-empty folder without the mark is refused: it is somebody else's, and spacp will
    neither fill it nor, later, remove anything from it.
    """
    path = Path(path)
    mark = path / CACHE_MARK
    check_folder_path(path, "cache")
    if mark.is_file():
        return path
    created = not path.exists()
    if not created and any(path.iterdir()):
        raise ValueError(f"cache folder {path} is not empty and is not a spacp cache (no "
                         f"{CACHE_MARK} in it); give an empty or new folder")
    path.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(mark, json.dumps({"spacp_cache": True, "created": created}).encode())
    return path


def release_cache_folder(path):
    """Remove what spacp put into a cache folder claimed by :func:`claim_cache_folder`: its
    mark and the cache entries (``joblib/`` and joblib's ``.gitignore``); the folder itself only if spacp created it
    and nothing else is in it. Anything else in the folder stays."""
    path = Path(path)
    mark = path / CACHE_MARK
    if not mark.is_file():
        return
    try:
        created = bool(json.loads(mark.read_text()).get("created"))
    except (OSError, ValueError):
        created = False
    shutil.rmtree(path / "joblib", ignore_errors=True)
    ignore = path / ".gitignore"  # joblib's own, if it wrote one
    with contextlib.suppress(OSError):
        if ignore.read_text().startswith("# Created by joblib"):
            ignore.unlink()
    mark.unlink()
    if created:
        with contextlib.suppress(OSError):
            path.rmdir()  # only if empty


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
        image = to_uint8(image)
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
