"""Reading and writing images and files: atomic writes, errors that name the file."""

import contextlib
import hashlib
import json
import os
import re
import shutil
import stat
import sys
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
    if path.exists() and not path.is_file():  # written by a rename, it would be replaced
        raise ValueError(f"{path} is a {_special_kind(path)}, not a regular file: spacp "
                         "writes a file by renaming a complete one onto its path, which "
                         "would replace it; give a file path")
    blocker = _file_in_the_way(path)
    if blocker is not None:
        raise ValueError(f"cannot write {path}: {blocker} is a file, not a folder")


def real_path(path):
    """``path`` with ``..`` and symbolic links resolved, as far as they resolve: a link
    loop stays as it is (``Path.resolve`` raises on one), so that the error about it
    comes from the step that uses the path, naming it."""
    return Path(os.path.realpath(path))


def _special_kind(path):
    mode = os.stat(path).st_mode
    return ("FIFO" if stat.S_ISFIFO(mode) else "socket" if stat.S_ISSOCK(mode)
            else "device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "special file")


def check_not_an_input(out, inputs, option):
    """Refuse an output file ``out`` (given as ``option``) that is one of the command's
    input files, or an image's name (a frame replaced, or one that the folder's next load
    fails to decode) or one of spacp's own files (``.spacp*``: a predictions folder's
    manifest) inside one of its input folders. ``inputs``: ``(label, path or None)`` of
    the input files and folders."""
    out = Path(out)
    where = real_path(out.absolute().parent)
    for label, given in inputs:
        if given is None:
            continue
        given = Path(given)
        # (a folder the command is still to make, --predictions, counts as one)
        inside = (given.is_dir() or not given.exists()) and where == real_path(given)
        if inside and out.name.startswith(".spacp"):
            raise ValueError(f"{option} {out} is one of spacp's own files (a manifest, a "
                             f"mark, a lock) inside {label} {given}: choose another path")
        if inside and out.suffix.lower() in IMAGE_SUFFIXES:
            raise ValueError(f"{option} {out} is an image's name inside {label} {given}, "
                             "which the command reads: choose a path outside it")
        if not given.is_dir() and out.exists() and given.exists() and os.path.samefile(out, given):
            raise ValueError(f"{option} {out} is {label} {given}, which the command reads: "
                             "writing it would destroy it; choose another path")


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
    fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=f"-{_short(path.name)}{_TMP_SUFFIX}",
                               dir=path.parent)
    os.close(fd)
    # a file replaced keeps its permissions (a private model stays private); mkstemp makes
    # 0600 files, and a new one gets what the umask gives an ordinary file
    mode = (stat.S_IMODE(os.stat(path).st_mode) if path.is_file()
            else 0o666 & ~_umask())
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


#: the longest file name (in bytes) of the common file systems; a temporary name stays below
_NAME_MAX = 255
#: the bytes a temporary name adds to (its part of) the name: prefix, 8 random, "-", suffix
_TMP_EXTRA = len(_TMP_PREFIX) + 8 + 1 + len(_TMP_SUFFIX)


def _short(name):
    """``name``, cut (at a character boundary) so that the temporary name built from it
    fits in ``_NAME_MAX`` bytes: a file name of 255 bytes can still be written."""
    room = _NAME_MAX - _TMP_EXTRA
    if len(os.fsencode(name)) <= room:
        return name
    out = ""
    for ch in name:
        if len(os.fsencode(out + ch)) > room:
            break
        out += ch
    return out or "x"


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


def _identity(path):
    """``[device, inode]`` of a folder: what a copy of it (or a mark copied into another
    folder) does not share."""
    st = os.stat(path)
    return [int(st.st_dev), int(st.st_ino)]


def _own_mark(path):
    """The mark of ``path`` if it proves the folder a cache of spacp's (written by
    :func:`claim_cache_folder` for this very folder), else None; also whether a mark is
    there at all."""
    mark = path / CACHE_MARK
    if not mark.is_file():
        return None, False
    try:
        content = json.loads(mark.read_text())
    except (OSError, ValueError):
        return None, True
    if (not isinstance(content, dict) or content.get("spacp_cache") is not True
            or content.get("folder") != _identity(path)):
        return None, True  # forged, edited, or copied here from another folder
    return content, True


def claim_cache_folder(path, created=None, check_only=False):
    """Make ``path`` a cache folder of spacp's, or refuse: returns the folder.

    A missing folder is created and marked as created by spacp; an empty one is marked as
    used by spacp; one that carries spacp's mark already (an interrupted run) is reused.
    The mark records the folder's identity (device and inode), so a mark copied into
    another folder, or written by hand, proves nothing: such a folder is refused, as is a
    non-empty folder without the mark. It is somebody else's, and spacp will neither fill
    it nor, later, remove anything from it. A folder spacp creates is private (0700), and
    one another user owns or every user can write is refused: the entries are pickles.
    ``created``: whether spacp made the folder, when the caller made it to hold the lock
    (:func:`folder_lock`; its lock file is no content); None: whether it is missing now.
    ``check_only``: refuse as the claim would, writing nothing (before the lock is taken,
    so that a folder refused is not touched).
    """
    path = Path(path)
    mark = path / CACHE_MARK
    check_folder_path(path, "cache")
    if path.is_dir():
        _check_private(path)
    own, marked = _own_mark(path) if path.is_dir() else (None, False)
    if own is not None:
        return path
    if marked:
        raise ValueError(f"cache folder {path} holds a {CACHE_MARK} that spacp did not write "
                         "for this folder (copied from another folder, or edited); spacp "
                         "uses and cleans only caches it created: give an empty or new folder")
    if created is None:
        created = not path.exists()
    if path.exists() and any(p.name != LOCK_NAME for p in path.iterdir()):
        raise ValueError(f"cache folder {path} is not empty and is not a spacp cache (no "
                         f"{CACHE_MARK} in it); give an empty or new folder")
    if check_only:
        return path
    if not path.exists():
        _make_private_folder(path)
    write_bytes_atomic(mark, json.dumps({"spacp_cache": True, "created": created,
                                         "folder": _identity(path)}).encode())
    return path


def _make_private_folder(path):
    """A cache folder made 0700: its entries are pickles, and nobody else may plant one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.mkdir(mode=0o700)


def _check_private(folder):
    """Refuse a cache folder another user owns or every user can write: its entries are
    joblib's pickles, and loading a pickle runs whatever code it names."""
    info = os.stat(folder)
    uid = getattr(os, "getuid", lambda: None)()
    if uid is not None and info.st_uid != uid:
        raise ValueError(f"cache folder {folder} belongs to another user (uid {info.st_uid}): "
                         "its entries are pickles, which run code when loaded; give a folder "
                         "of your own")
    if info.st_mode & stat.S_IWOTH:
        raise ValueError(f"cache folder {folder} can be written by every user (mode "
                         f"{stat.S_IMODE(info.st_mode):o}): its entries are pickles, which run "
                         "code when loaded; give a folder only you can write (chmod o-w)")


@contextlib.contextmanager
def cache_folder(path, keep=False):
    """Hold ``path`` as this run's cache folder for the ``with`` block: made (private) if
    missing, locked (:func:`folder_lock`: a second run on the same cache waits for none,
    it is refused at once), claimed (:func:`claim_cache_folder`) and, when the block ends
    without an error and ``keep`` is false, released (:func:`release_cache_folder`), the
    folder removed if spacp made it and nothing else is in it."""
    path = Path(path)
    check_folder_path(path, "cache")
    if path.is_symlink() and not path.exists():
        raise ValueError(f"cache folder {path} is a symbolic link to nothing "
                         f"({os.readlink(path)}); give a folder")
    created = not path.exists()
    if not created:  # refused before its lock file is written into it
        claim_cache_folder(path, check_only=True)
    if created:
        _make_private_folder(path)
    remove = False
    try:
        with folder_lock(path, "cache folder"):
            claim_cache_folder(path, created=created)
            yield path
            if not keep:
                remove = release_cache_folder(path)
    except BaseException:
        if created:  # refused before anything was cached: removed if still empty
            with contextlib.suppress(OSError):
                path.rmdir()
        raise
    if remove:
        with contextlib.suppress(OSError):
            path.rmdir()  # only if empty (the lock file is gone with the lock)


def release_cache_folder(path):
    """Remove what spacp put into a cache folder claimed by :func:`claim_cache_folder`: its
    mark and the cache entries (``joblib/`` and joblib's ``.gitignore``); the folder itself
    only if spacp created it and nothing else is in it. Anything else in the folder stays,
    and a folder whose mark does not prove it spacp's (see :func:`claim_cache_folder`)
    is left as it is. Returns whether spacp created the folder (so that a caller holding
    its lock removes it, empty, once the lock is gone)."""
    path = Path(path)
    own, _ = _own_mark(path) if path.is_dir() else (None, False)
    if own is None:
        return False
    created = bool(own.get("created"))
    shutil.rmtree(path / "joblib", ignore_errors=True)
    ignore = path / ".gitignore"  # joblib's own, if it wrote one
    with contextlib.suppress(OSError):
        if ignore.read_text().startswith("# Created by joblib"):
            ignore.unlink()
    (path / CACHE_MARK).unlink()
    if created:
        with contextlib.suppress(OSError):
            path.rmdir()  # only if empty
    return created


def check_writable(path):
    """A clear error, before any work, when the file ``path`` cannot be created: it is a
    folder, an ancestor is a file, or the nearest existing folder does not take new files
    (tried with a temporary file of spacp's, removed at once), or its name is longer than
    a file system takes."""
    path = Path(path)
    check_file_path(path)
    for part in path.parts:
        if len(os.fsencode(part)) > _NAME_MAX:
            raise ValueError(f"cannot write {path}: the name {part[:40]}... is "
                             f"{len(os.fsencode(part))} bytes long, too long for a file system "
                             f"(at most {_NAME_MAX})")
    folder = next((p for p in path.absolute().parents if p.exists()), None)
    if folder is None:
        return
    try:
        fd, probe = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=f"-probe{_TMP_SUFFIX}",
                                     dir=folder)
    except OSError as exc:
        raise ValueError(f"cannot write {path}: {folder} does not take new files "
                         f"({exc.strerror or exc})") from None
    os.close(fd)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(probe)


class FolderInUseError(ValueError):
    """Another process of spacp is writing into the folder."""


#: the lock file of a folder that a run of spacp writes into (held for the whole run)
LOCK_NAME = ".spacp-lock"


@contextlib.contextmanager
def folder_lock(folder, what="folder"):
    """Hold the lock of ``folder`` (created if missing) for the ``with`` block, or raise
    :class:`FolderInUseError` at once if another process holds it.

    An operating-system lock (``fcntl.flock``) on ``folder/.spacp-lock``: released by the
    system when the process ends, however it ends, so a killed run never blocks the next.
    Without ``fcntl``, the lock file is created exclusively and holds the process id; a
    file whose process is gone is taken over. The lock file is removed on leaving.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    try:
        import fcntl  # POSIX only: elsewhere a lock file with O_EXCL
    except ImportError:  # pragma: no cover - not POSIX
        fcntl = None
    if fcntl is None:  # pragma: no cover
        with _pid_lock(lock, folder, what):
            yield
        return
    while True:
        fd = _open_lock(lock, folder, what)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read_pid(fd)
            os.close(fd)
            raise FolderInUseError(
                f"{what} {folder} is in use by another spacp run"
                f"{f' (process {holder})' if holder else ''}; wait for it to finish, or "
                "write into another folder") from None
        try:  # the file may have been removed by the run that held it before: retry
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        with contextlib.suppress(OSError):  # (a read-only lock file keeps what it holds)
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def _open_lock(lock, folder, what):
    """A descriptor of the lock file ``lock`` (created if missing). A lock path that is a
    symbolic link or not an ordinary file is refused: spacp never writes through it to
    another file (``O_NOFOLLOW``), nor removes somebody else's folder. A lock file that
    cannot be written (read-only) is locked as it is, read-only."""
    def refuse(kind):
        return ValueError(f"{what} {folder} holds {lock.name}, which is {kind}, not the "
                          "lock file spacp writes there; remove it (spacp creates its lock "
                          "itself), or write into another folder")
    if lock.is_symlink():
        raise refuse("a symbolic link")
    if lock.exists() and not lock.is_file():
        raise refuse("a folder" if lock.is_dir() else "not an ordinary file")
    flags = os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        try:
            fd = os.open(lock, os.O_RDWR | flags, 0o666 & ~_umask())
        except PermissionError:
            if not lock.is_file():
                raise
            fd = os.open(lock, os.O_RDONLY | flags)
    except OSError:
        if lock.is_symlink():  # (appeared meanwhile: O_NOFOLLOW refused it)
            raise refuse("a symbolic link") from None
        if lock.exists() and not lock.is_file():
            raise refuse("not an ordinary file") from None
        raise
    if os.fstat(fd).st_nlink > 1:  # a hard link: writing the pid would write another file
        os.close(fd)
        raise refuse("a hard link to another file")
    return fd


def _read_pid(fd):
    with contextlib.suppress(OSError, ValueError):
        return int(os.pread(fd, 32, 0).decode().strip() or 0) or None
    return None


@contextlib.contextmanager
def _pid_lock(lock, folder, what):  # pragma: no cover - platforms without fcntl
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
            break
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip())
                os.kill(pid, 0)
            except (OSError, ValueError):  # its process is gone: a killed run's
                with contextlib.suppress(OSError):
                    lock.unlink()
                continue
            raise FolderInUseError(f"{what} {folder} is in use by another spacp run (process "
                                   f"{pid}); wait for it to finish, or write into another "
                                   "folder") from None
    else:
        raise FolderInUseError(f"{what} {folder} is in use by another spacp run")
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()


def point_at_null(fd):
    """File descriptor ``fd`` (open or closed) onto the null device, inherited by child
    processes (joblib's workers)."""
    null = os.open(os.devnull, os.O_WRONLY)
    if null != fd:  # (a closed fd is the lowest free one, and so often null itself)
        os.dup2(null, fd)  # inheritable, as dup2 makes it
        os.close(null)
    else:
        os.set_inheritable(fd, True)


def silence_stdout():
    """Point stdout at the null device, so that the interpreter's last flush of what is
    still buffered for a closed pipe does not print a traceback."""
    try:
        point_at_null(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real file behind stdout (a test's)
        pass


def printable(text):
    r"""``text`` safe to print on a terminal: a file name's bytes that are not UTF-8 (kept
    as surrogates) as ``\xNN``, every other character that is not printable (control
    characters, escapes, line breaks) as its Python escape; printable text, accents and
    CJK included, as it is.

    >>> from spacp._io import printable
    >>> printable("caf\u00e9 \x1b[31m\udce9\n")
    'café \\x1b[31m\\xe9\\n'
    """
    return "".join(c if c.isprintable() else
                   f"\\x{ord(c) - 0xDC00:02x}" if 0xDC80 <= ord(c) <= 0xDCFF else
                   repr(c)[1:-1] for c in text)


def write_bytes_atomic(path, data):
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def write_image(path, image):
    """Write a uint8 (or uint16) RGB or grey image atomically; the suffix chooses the format."""
    write_image_hashed(path, image)


def write_image_hashed(path, image):
    """:func:`write_image`, returning the SHA-256 (hex) of the bytes written (what a
    manifest records to prove the file spacp's)."""
    path = Path(path)
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as {path.suffix!r}")
    data = buf.tobytes()
    write_bytes_atomic(path, data)
    return hashlib.sha256(data).hexdigest()


#: the environment variable that raises (or lowers) the largest image spacp decodes
MAX_PIXELS_VARIABLE = "SPACP_MAX_IMAGE_PIXELS"
#: the default of that limit: 100 megapixels, far above any camera's frame (854x480 is
#: 0.4 megapixels, a 50-megapixel still camera half the limit)
DEFAULT_MAX_IMAGE_PIXELS = 100_000_000


def max_image_pixels():
    """The largest image (width times height) that spacp decodes or makes:
    ``SPACP_MAX_IMAGE_PIXELS`` if set, else 100 million."""
    text = os.environ.get(MAX_PIXELS_VARIABLE)
    if text is None or not text.strip():
        return DEFAULT_MAX_IMAGE_PIXELS
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"the environment variable {MAX_PIXELS_VARIABLE} must be a positive "
                         f"whole number of pixels written in digits (e.g. 200000000), got "
                         f"{text!r}")
    return value


def check_image_pixels(width, height, what):
    """A ValueError naming ``what`` if a ``width`` x ``height`` image exceeds the limit."""
    limit = max_image_pixels()
    pixels = int(width) * int(height)
    if pixels > limit:
        raise ValueError(
            f"{what} is {width}x{height} pixels ({_pixel_count(pixels)}), above the limit "
            f"of {_pixel_count(limit)}; set the environment variable {MAX_PIXELS_VARIABLE} "
            "to a larger number of pixels to allow it")


def _pixel_count(n):
    """``n`` pixels in words: megapixels when that reads well, else the exact count."""
    return f"{n / 1e6:.3g} megapixels" if n >= 1_000_000 else f"{n} pixels"


def _jpeg_size(data):
    """(width, height) of the first frame header of a JPEG, or None."""
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image, start of scan: no frame header before
            return None
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD,
                      0xCE, 0xCF):
            if i + 9 > n:
                return None
            width = int.from_bytes(data[i + 7:i + 9], "big")
            return width, int.from_bytes(data[i + 5:i + 7], "big")
        if length < 2:
            return None
        i += 2 + length
    return None


def _tiff_size(data):
    """(width, height) of the first image (IFD) of a TIFF, or None."""
    order = "little" if data[:2] == b"II" else "big"

    def num(at, size):
        return int.from_bytes(data[at:at + size], order) if at + size <= len(data) else None

    ifd = num(4, 4)
    count = num(ifd, 2) if ifd is not None else None
    if count is None:
        return None
    size = {}
    for k in range(min(count, 4096)):
        at = ifd + 2 + 12 * k
        tag, kind = num(at, 2), num(at + 2, 2)
        if tag is None or kind is None:
            return None
        if tag in (256, 257):
            value = num(at + 8, 2) if kind == 3 else num(at + 8, 4)
            if value is None:
                return None
            size[tag] = value
    return (size[256], size[257]) if len(size) == 2 else None


def _pnm_size(data):
    tokens, i = [], 2
    text = bytes(data[:4096])
    while len(tokens) < 2 and i < len(text):
        c = text[i:i + 1]
        if c == b"#":
            j = text.find(b"\n", i)
            i = len(text) if j < 0 else j + 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(text) and text[j:j + 1].isdigit():
                j += 1
            if j == i:
                return None
            tokens.append(int(text[i:j]))
            i = j
    return tuple(tokens) if len(tokens) == 2 else None


def image_header_size(data):
    """``(width, height)`` that an image file's header declares, read without decoding
    (PNG, JPEG, BMP, WebP, PPM/PGM, GIF, TIFF), or None for another or an unreadable
    header."""
    head = bytes(data[:64])
    if head.startswith(b"\x89PNG\r\n\x1a\n") and len(head) >= 24:
        if head[12:16] != b"IHDR":  # not a PNG: IHDR comes first (the decoder refuses it)
            return None
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head.startswith(b"\xff\xd8"):  # the whole file (no copy): a frame header may follow
        # megabytes of other segments
        if isinstance(data, (bytes, bytearray, memoryview)):
            return _jpeg_size(memoryview(data).cast("B"))
        return _jpeg_size(memoryview(np.ascontiguousarray(data, np.uint8).reshape(-1)))
    if head[:6] in (b"GIF87a", b"GIF89a") and len(head) >= 10:
        return int.from_bytes(head[6:8], "little"), int.from_bytes(head[8:10], "little")
    if head[:4] in (b"II*\0", b"MM\0*"):
        return _tiff_size(bytes(data[:1 << 24]))
    if head.startswith(b"BM") and len(head) >= 26:
        return (abs(int.from_bytes(head[18:22], "little", signed=True)),
                abs(int.from_bytes(head[22:26], "little", signed=True)))
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP" and len(head) >= 30:
        kind = head[12:16]
        if kind == b"VP8X":
            return (int.from_bytes(head[24:27], "little") + 1,
                    int.from_bytes(head[27:30], "little") + 1)
        if kind == b"VP8 ":
            return (int.from_bytes(head[26:28], "little") & 0x3FFF,
                    int.from_bytes(head[28:30], "little") & 0x3FFF)
        if kind == b"VP8L":
            bits = int.from_bytes(head[21:25], "little")
            return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if head[:1] == b"P" and head[1:2] in (b"2", b"3", b"5", b"6"):
        return _pnm_size(data)
    return None


def decode_image(path):
    """Decode an image file to uint8 RGB ``(H, W, 3)``; also return what was converted.

    The pixels are taken as stored (``cv2.IMREAD_UNCHANGED``): an EXIF orientation tag is
    not applied.

    The size the file's header declares is checked before anything is decoded (PNG,
    JPEG, BMP, WebP, PPM/PGM, GIF, TIFF): an image of more than ``SPACP_MAX_IMAGE_PIXELS`` pixels
    (default 100 million) is refused, so that a small file declaring a huge image cannot
    take the memory and the time of decoding it.

    Returns
    -------
    image : ndarray of uint8, shape (H, W, 3)
    notes : tuple of str
        Any of ``"grey"`` (promoted to RGB), ``"alpha"`` (alpha dropped) and ``"16-bit"``
        (scaled to 8 bits).

    Raises
    ------
    ImageReadError
        Naming the file, if it is missing, truncated, corrupt, not an image, or larger
        than the limit.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):  # a folder; a pipe or a device would block or never end
            what = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
            raise ImageReadError(f"cannot read image file {path}: {what}")
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise ImageReadError(f"cannot read image file {path}: {exc.strerror or exc}") from None
    size = image_header_size(data)
    if size is not None:
        try:
            check_image_pixels(*size, f"image file {path}")
        except ValueError as exc:
            raise ImageReadError(str(exc)) from None
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error as exc:  # OpenCV's own limits and decoder failures
        lines = str(exc).strip().splitlines() or ["decoder error"]
        reason = re.sub(r"^OpenCV\([^)]*\)\s*\S+:\d+:\s*error:\s*", "", lines[-1])
        raise ImageReadError(f"cannot decode image file {path}: {reason}") from None
    if image is None:
        raise ImageReadError(f"cannot decode image file {path}: truncated, corrupt or not an image")
    if image.ndim not in (2, 3) or min(image.shape[:2]) < 1:
        raise ImageReadError(f"cannot decode image file {path}: an image of shape {image.shape}")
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
    elif image.shape[2] != 3:
        raise ImageReadError(f"image file {path} has {image.shape[2]} channels")
    else:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image, tuple(notes)


#: what decode_image converted, in words for warnings
NOTES = {
    "grey": "grey image promoted to RGB",
    "alpha": "alpha channel ignored",
    "16-bit": "16-bit image scaled to 8 bits",
}
