"""The Nordland dataset: frames from the NRK videos, the paper's splits, the fetched frames."""

import os
import re
import sys
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from .._io import (
    IMAGE_SUFFIXES,
    check_folder_path,
    check_image_pixels,
    folder_lock,
    remove_stale_temporaries,
    write_image_hashed,
)
from .._provenance import OutputRecord
from .._sequence import AlignedDataset
from .._validation import parse_size
from . import _fetch
from .folders import _natural_key, load_aligned, load_sequence

__all__ = ["data_home", "load_nordland", "extract_frames", "nordland_splits", "NordlandSplits"]

#: environment variable naming the folder that holds spacp's real data sets
DATA_ENV = "SPACP_DATA"


def data_home(path=None):
    """The folder that holds real data sets (such as ``nordland_64x32/``).

    Parameters
    ----------
    path : str or path, optional
        Used if given; otherwise the environment variable ``SPACP_DATA``; otherwise the
        platform's cache folder for spacp (``~/.cache/spacp`` on Linux), where
        ``spacp fetch nordland`` puts the frames, if it exists.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileNotFoundError
        If the folder does not exist, or none is given, ``SPACP_DATA`` is not set and
        nothing was fetched into the cache folder (the message says how to get the frames).

    Examples
    --------
    >>> import tempfile
    >>> from spacp.datasets import data_home
    >>> folder = tempfile.mkdtemp()
    >>> data_home(folder).is_dir()
    True
    """
    if path is None:
        path = os.environ.get(DATA_ENV, "")
        if not path.strip():  # unset, empty or blank
            path = _fetch.cache_folder()
            if not path.is_dir():
                raise FileNotFoundError(
                    f"no data folder given: pass data_home=... or set the environment variable "
                    f"{DATA_ENV}; or get the Nordland frames with one command, `spacp fetch "
                    f"nordland` (into {path}, found here without either)"
                )
    if not str(path).strip():
        raise FileNotFoundError(f"the data folder is empty ({str(path)!r}): pass a folder, or "
                                f"None for ${DATA_ENV}")
    try:
        path = Path(path).expanduser()
    except RuntimeError:  # "~nosuchuser/...": no home to expand it to
        where = f" (${DATA_ENV})" if str(path) == os.environ.get(DATA_ENV) else ""
        raise FileNotFoundError(f"data folder {path}{where}: its ~ names no user's home "
                                "folder here") from None
    if not path.is_dir():
        state = "is a file, not a folder" if path.exists() else "does not exist"
        raise FileNotFoundError(f"data folder {path} {state}")
    return path


def load_nordland(name="nordland_64x32", data_home=None, conditions=("summer", "winter"), *,
                  check="first", frames=None):
    """Aligned Nordland frames from the data folder (one sub-folder per season).

    Parameters
    ----------
    name : str, default="nordland_64x32"
        The data set's folder inside the data home (``nordland_64x32`` or ``nordland_854x480``
        for the frames shipped beside spacp, or a folder of your own extraction).
    data_home : str or path, optional
        See :func:`data_home`; default ``$SPACP_DATA``.
    conditions : sequence of str, default=("summer", "winter")
        Sub-folders to load; frame ``i`` of each shows the same place.
    check : {"all", "first"}, default="first"
        As in :func:`load_sequence`.
    frames : iterable of int, optional
        The frame numbers to load (file ``NNNNN.png`` is frame ``NNNNN``), in that order;
        default every frame of the folder. ``range(17, 1800)`` gives the 1,783 pairs every
        real-frame table of spacp's docs was measured on, out of the 3,576 that
        :func:`fetch_nordland` downloads. A frame missing from a condition is an error
        naming it; other files of the folders do not matter. Without ``frames``, folders of
        numbered frames (``NNNNN.png``) must hold the same numbers in every condition and no
        other image (an error names the difference: a partial fetch, a stray image), since
        frames are paired by position.

    Returns
    -------
    AlignedDataset
        Frame ``i`` of every condition shows place ``i`` (with ``frames``: the ``i``-th
        frame asked for).

    See Also
    --------
    fetch_nordland : Downloads ``nordland_64x32/`` into the data home.

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_nordland
    >>> root = tempfile.mkdtemp()
    >>> for season in ("summer", "winter"):
    ...     for i in range(4):
    ...         write_image(f"{root}/mini/{season}/{i:05d}.png", np.zeros((32, 64, 3), np.uint8))
    >>> load_nordland("mini", data_home=root).n_frames
    4
    >>> load_nordland("mini", data_home=root, frames=range(1, 3))["winter"].names
    ('00001.png', '00002.png')
    """
    if isinstance(conditions, str):  # one condition, not its letters
        conditions = (conditions,)
    try:
        conditions = tuple(conditions)
    except TypeError:
        raise TypeError(f"conditions must be condition names (such as ('summer', "
                        f"'winter')), got {conditions!r}") from None
    if not conditions or not all(isinstance(c, str) and c for c in conditions):
        raise ValueError(f"conditions must be one or more condition names (folder names "
                         f"such as 'summer'), got {conditions!r}")
    if len(set(conditions)) < len(conditions):
        raise ValueError(f"conditions names a condition twice: {conditions!r}")
    root = globals()["data_home"](data_home) / name
    if not root.is_dir():
        hint = (" (get it with one command: `spacp fetch nordland`, or "
                "spacp.datasets.fetch_nordland())" if name == "nordland_64x32" else "")
        raise FileNotFoundError(f"no data set {name!r} in {root.parent}{hint}")
    if frames is None:
        _same_frames(root, conditions)
        return load_aligned({c: root / c for c in conditions}, check=check, name=name)
    for c in conditions:
        if not (root / c).is_dir():
            raise FileNotFoundError(f"no folder {root / c}")
    # frames picked by number: other files of a folder (a user's own) do not matter
    sequences = {str(c): load_sequence(root / c, check=check) for c in conditions}
    return _select_frames(sequences, frames, root, name)


def _frame_number(stem):
    """The frame number of a file stem of ASCII digits (``00017``), else None (``²`` and
    other characters ``str.isdigit`` takes are not numbers ``int`` reads)."""
    return int(stem) if stem.isascii() and stem.isdigit() else None


def _duplicate_frames(folder, names):
    """An error naming the files of ``folder`` that hold the same frame number (``0001.png``
    and ``00001.png``): either could be paired with the other condition's frame."""
    by_number = {}
    for file_name in names:
        k = _frame_number(Path(file_name).stem)
        if k is not None:
            by_number.setdefault(k, []).append(Path(file_name).name)
    twice = {k: sorted(v) for k, v in sorted(by_number.items()) if len(v) > 1}
    if twice:
        k, files = next(iter(twice.items()))
        raise ValueError(
            f"{folder} holds frame {k:05d} in {len(files)} files ({', '.join(files)})"
            f"{f' and {len(twice) - 1} more frames twice' if len(twice) > 1 else ''}: "
            "keep one file a frame")


def _same_frames(root, conditions):
    """Every condition holds the same frame numbers, when all its images are numbered
    (``NNNNN.png``): a partial fetch (one season further than the other) would otherwise be
    paired by position, frame ``i`` of one season with another place in the next."""
    numbers = {}
    for c in conditions:
        folder = root / c
        if not folder.is_dir():
            return  # load_aligned names it
        images = [p for p in folder.iterdir()
                  if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")]
        numbered = {_frame_number(p.stem) for p in images} - {None}
        if not numbered:
            return  # not frames numbered by place: aligned by position, as load_aligned does
        strays = sorted(p.name for p in images if _frame_number(p.stem) is None)
        if strays:
            raise ValueError(
                f"{folder} holds numbered frames (NNNNN.png) and other images "
                f"({', '.join(strays[:3])}{' ...' if len(strays) > 3 else ''}), which would "
                "shift the pairing of every frame after them: move those away, or pass "
                "frames= to load frames by number")
        _duplicate_frames(folder, [p.name for p in images])
        numbers[c] = numbered
    union = set().union(*numbers.values())
    lacking = {c: sorted(union - got) for c, got in numbers.items() if union - got}
    if lacking:
        parts = []
        for c, absent in lacking.items():
            shown = ", ".join(f"{k:05d}" for k in absent[:3]) + (" ..." if len(absent) > 3 else "")
            parts.append(f"{c}/ lacks {len(absent)} ({shown})")
        raise ValueError(
            f"the conditions of {root} hold different frames ({'; '.join(parts)}), so frame i "
            "of one would be paired with another place in the other: an interrupted or partial "
            "fetch? complete it with `spacp fetch nordland` (spacp.datasets.fetch_nordland), "
            "or pass frames= with frames every condition holds"
        )


def _select_frames(sequences, frames, root, name):
    """The frames numbered ``frames`` (file stems) of every condition, places 0, 1, ..."""
    if isinstance(frames, (str, bytes)) or not hasattr(frames, "__iter__"):
        raise TypeError(f"frames must be frame numbers (a range or a list of ints), got "
                        f"{frames!r}")
    wanted = []
    for k in frames:
        if isinstance(k, bool) or not hasattr(k, "__index__"):
            raise TypeError(f"frames must hold integers, got {k!r}")
        wanted.append(int(k))
    if not wanted:
        raise ValueError("frames is empty: no frame to load")
    picked = {}
    for c, seq in sequences.items():
        position = {}
        for i, file_name in enumerate(seq.names):
            k = _frame_number(Path(file_name).stem)
            if k is not None:
                position.setdefault(k, []).append(i)
        twice = [seq.names[i] for k in dict.fromkeys(wanted) for i in position.get(k, ())
                 if len(position[k]) > 1]
        if twice:
            _duplicate_frames(root / c, twice)
        position = {k: v[0] for k, v in position.items()}
        absent = [k for k in wanted if k not in position]
        if absent:
            shown = ", ".join(f"{k:05d}" for k in absent[:5]) + (" ..." if len(absent) > 5 else "")
            raise ValueError(
                f"{len(absent)} of the {len(wanted)} frames asked for are not in {root / c} "
                f"(frame {shown}); fetch them with `spacp fetch nordland` or pass frames= "
                "within the folder's"
            )
        picked[c] = seq[[position[k] for k in wanted]]
    return AlignedDataset(picked, name=name)


class NordlandSplits(NamedTuple):
    """Frame index ranges of the Nordland protocol (training, unused gap, validation).

    Attributes
    ----------
    train : range
        The training frames.
    gap : range
        The frames left out between training and validation.
    validation : range
        The validation frames.

    Examples
    --------
    >>> from spacp.datasets import NordlandSplits
    >>> NordlandSplits(range(0, 2), range(2, 3), range(3, 5)).validation
    range(3, 5)
    """

    train: range
    gap: range
    validation: range


def nordland_splits(n_frames=None, train=900, gap=200, validation=2700):
    """The training / gap / validation frame ranges of the paper's Nordland protocol.

    The paper extracts 30 minutes at 2 Hz (3,600 frames) and uses the first 900 for
    training, leaves 200 unused (the train stops at a station) and validates on 2,700:
    900 + 200 + 2,700 = 3,800 does not fit into 3,600, so the sizes are parameters.

    Parameters
    ----------
    n_frames : int, optional
        Frames available; if given, the splits are checked against it.
    train, gap : int, default=900, 200
    validation : int or None, default=2700
        None takes every frame after the gap (needs ``n_frames``).

    Returns
    -------
    NordlandSplits
        Three ``range`` objects.

    Examples
    --------
    >>> from spacp.datasets import nordland_splits
    >>> nordland_splits()
    NordlandSplits(train=range(0, 900), gap=range(900, 1100), validation=range(1100, 3800))
    >>> nordland_splits(3600, validation=None).validation
    range(1100, 3600)
    """
    def count(label, value):  # a Python int: numpy's uint8 wrapped around (gap=range(200, 44))
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                or value < 0:
            raise ValueError(f"{label} must be a non-negative integer, got {value!r}")
        return int(value)

    train, gap = count("train", train), count("gap", gap)
    n_frames = None if n_frames is None else count("n_frames", n_frames)
    if validation is None:
        if n_frames is None:
            raise ValueError("validation=None (the rest) needs n_frames")
        if train + gap >= n_frames:
            raise ValueError(f"train + gap = {train} + {gap} = {train + gap} frames, but only "
                             f"{n_frames} are available: no frame is left to validate on")
        validation = n_frames - train - gap
    validation = count("validation", validation)
    if n_frames is not None and train + gap + validation > n_frames:
        raise ValueError(
            f"train + gap + validation = {train} + {gap} + {validation} = "
            f"{train + gap + validation} frames, but only {n_frames} are available; pass "
            "validation=None to validate on the rest"
        )
    return NordlandSplits(
        range(0, train), range(train, train + gap), range(train + gap, train + gap + validation)
    )


def _seconds(value, label):
    if isinstance(value, str):
        m = re.fullmatch(r"(?:(\d+):)?(?:(\d+):)?(\d+(?:\.\d*)?)", value.strip())
        if not m:
            raise ValueError(f"{label} must be seconds or 'HH:MM:SS', got {value!r}")
        parts = [p for p in m.groups() if p is not None]
        seconds = 0.0
        for p in parts:
            seconds = seconds * 60 + float(p)
        if not np.isfinite(seconds):  # "1000...0" digits past a float's range
            raise ValueError(f"{label} must be a finite number of seconds, got {value!r}")
        return seconds
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{label} must be seconds or 'HH:MM:SS', got {value!r}")
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must be seconds or 'HH:MM:SS', got {value!r}") from None
    if not np.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{label} must be a non-negative number of seconds, got {value!r}")
    return seconds


def _check_pattern(pattern):
    """``pattern`` formats every frame number into its own image file name in ``out_dir``
    (one positional field, ``{:05d}``), or a ValueError says what it does instead."""
    if not isinstance(pattern, str):
        raise ValueError(f"pattern must be a file name with one field for the frame number "
                         f"(such as 'image-{{:05d}}.png'), got {pattern!r}")
    # frames 1-1,000 and the numbers where widths change: what load_sequence must read back
    numbers = [*range(1, 1001), 9999, 10000, 10001, 99999, 100000, 100001, 999999, 1000000]
    try:
        names = [pattern.format(k) for k in numbers]
    except (IndexError, KeyError, ValueError, AttributeError, TypeError) as exc:
        raise ValueError(f"pattern {pattern!r} must hold one field for the frame number, "
                         f"as 'image-{{:05d}}.png' does ({type(exc).__name__}: {exc})") from None
    if len(set(names)) < len(names):
        a, b = next((numbers[i], numbers[j]) for j in range(len(names)) for i in range(j)
                    if names[i] == names[j])
        raise ValueError(f"pattern {pattern!r} gives frames {a} and {b} the same file name "
                         f"({pattern.format(a)!r}): it needs a field for the frame number, "
                         "as 'image-{:05d}.png' has")
    for name in names:
        if (name in (".", "..") or Path(name).name != name or "/" in name or os.sep in name
                or "\0" in name or len(name.encode("utf-8", "surrogateescape")) > 255):
            raise ValueError(f"pattern {pattern!r} gives the file name {name!r}, which is not "
                             "a name inside out_dir")
        if name.startswith("."):
            raise ValueError(f"pattern {pattern!r} gives the hidden file name {name!r}, which "
                             "load_sequence does not read")
        if Path(name).suffix.lower() not in IMAGE_SUFFIXES or not cv2.haveImageWriter(name):
            raise ValueError(f"pattern {pattern!r} gives {name!r}, not an image file OpenCV "
                             f"writes (one of {', '.join(IMAGE_SUFFIXES)})")
    if sorted(names, key=_natural_key) != names:
        first = next(i for i, n in enumerate(sorted(names, key=_natural_key)) if n != names[i])
        raise ValueError(f"pattern {pattern!r} names frames in another order than their "
                         f"numbers (frame {numbers[first]} is {names[first]!r}): load_sequence "
                         "would read them out of order")


def _frame_size(size):
    """``(width, height)`` for cv2.resize from "WIDTHxHEIGHT" or (width, height)."""
    if isinstance(size, str):
        height, width = parse_size(size)
        check_image_pixels(width, height, f"size {size!r}")
        return width, height
    try:
        w, h = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be 'WIDTHxHEIGHT' or (width, height), got {size!r}") from None
    if w < 1 or h < 1:
        raise ValueError(f"size must be positive, got {size!r}")
    check_image_pixels(w, h, f"size {size!r}")
    return w, h


#: frames ahead beyond which the reader seeks rather than grabbing every frame in between
_SEEK_GAP = 250


class _FrameReader:
    """Source frames of a video by index, in increasing order: grabbed one by one when the
    next wanted frame is close, sought when it is more than ``_SEEK_GAP`` frames ahead."""

    def __init__(self, video):
        self.cap = cv2.VideoCapture(str(video))
        if not self.cap.isOpened():
            raise ValueError(f"OpenCV cannot open the video {video}")
        self.fps = self.cap.get(cv2.CAP_PROP_FPS)
        if not self.fps or not np.isfinite(self.fps) or self.fps <= 0:
            self.cap.release()
            raise ValueError(f"the video {video} does not report its frame rate")
        self.n_frames = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None
        self.position = 0  # the index of the frame the capture returns next
        self.last = (None, None)  # the last frame read, and its index

    def read(self, j):
        """Source frame ``j`` (BGR), or None past the end. Asked again for the frame just
        read (an output rate above the video's: two output times nearest to one source
        frame), it returns that frame again, as avconv repeats it."""
        if j == self.last[0]:
            return self.last[1]
        if j < self.position:  # behind: seek back (never the case for increasing times)
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, j)
            self.position = j
        if j - self.position > _SEEK_GAP:
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, j)
            self.position = j
        while self.position < j and self.cap.grab():
            self.position += 1
        ok, frame = self.cap.read()
        if not ok or self.position != j:
            return None
        self.position += 1
        self.last = (j, frame)
        return frame

    def close(self):
        self.cap.release()


def _frame_times(start_s, end_s, fps):
    """The output times ``start + k / fps`` (k = 0, 1, ...) before ``end_s`` (None: no end)."""
    k = 0
    while end_s is None or start_s + k / fps < end_s - 1e-9:
        yield k, start_s + k / fps
        k += 1


def extract_frames(video, out_dir, fps=2.0, start=0.0, duration=None, size=(854, 480), *,
                   pattern="image-{:05d}.png", verbose=0):
    """Extract frames from a video at a fixed rate, by timestamp, as the paper's avconv recipes.

    Output frame ``k`` (written as ``image-{k+1:05d}.png``, numbered from 1 as avconv does)
    is the source frame nearest to the time ``start + k / fps``, so frame ``k`` of every
    season's (time-synchronised) video shows the same moment. Frames are resized with area
    interpolation and written atomically; a rerun skips frames already written, so an
    interrupted extraction resumes where it stopped.

    The paper's recipes:

    - training and validation: ``extract_frames(v, out, fps=2, start="02:02:00",
      duration=1800, size="854x480")``
    - test set: ``extract_frames(v, out, fps=0.1, size="854x480")`` (the whole video)

    Parameters
    ----------
    video : str or path
        A video file OpenCV can read.
    out_dir : str or path
    fps : float, default=2.0
        Output frames per second of video.
    start : float or str, default=0.0
        Seconds, or ``"HH:MM:SS"``.
    duration : float, str or None, default=None
        Length to extract; None for the rest of the video.
    size : str or (int, int), default=(854, 480)
        ``"WIDTHxHEIGHT"`` or ``(width, height)``, as avconv's ``-s``; None keeps the size.
    pattern : str, default="image-{:05d}.png"
        File name of frame ``k``, formatted with ``k + 1``.
    verbose : int, default=0
        Print progress to stderr when > 0.

    Returns
    -------
    list of pathlib.Path
        The frame files, in order (written now or found from an earlier run).

    Examples
    --------
    >>> import cv2, numpy as np, tempfile
    >>> from spacp.datasets import extract_frames
    >>> folder = tempfile.mkdtemp()
    >>> writer = cv2.VideoWriter(f"{folder}/v.avi", cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
    >>> for i in range(30):
    ...     _ = writer.write(np.full((24, 32, 3), 8 * i, np.uint8))
    >>> writer.release()
    >>> files = extract_frames(f"{folder}/v.avi", f"{folder}/frames", fps=2, size=None)
    >>> [f.name for f in files]
    ['image-00001.png', 'image-00002.png', 'image-00003.png', 'image-00004.png', 'image-00005.png', 'image-00006.png']
    """
    if isinstance(fps, (bool, np.bool_, bytes)):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"fps must be a positive number, got {fps!r}") from None
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    _check_pattern(pattern)
    start_s = _seconds(start, "start")
    end_s = None if duration is None else start_s + _seconds(duration, "duration")
    out_size = None if size is None else _frame_size(size)
    video = Path(video)
    if not video.is_file():
        raise FileNotFoundError(f"video file {video} does not exist")
    out_dir = Path(out_dir)
    check_folder_path(out_dir, "out_dir")
    st = video.stat()
    identity = {"video": video.name, "video_bytes": int(st.st_size),
                "video_mtime_ns": int(st.st_mtime_ns), "fps": fps, "start": start_s,
                "end": end_s, "size": None if out_size is None else list(out_size),
                "pattern": pattern}
    reader = _FrameReader(video)
    try:
        if fps > _MAX_OVERSAMPLING * reader.fps:
            raise ValueError(f"fps={fps:g} is more than {_MAX_OVERSAMPLING} times the video's "
                             f"{reader.fps:g} frames a second: every source frame would be written "
                             f"{fps / reader.fps:.0f} times")
        if (reader.n_frames is not None and reader.n_frames > 0  # OpenCV: -2**63 for a PNG
                and (end_s is None or end_s > start_s)
                and np.floor(start_s * reader.fps + 0.5) >= reader.n_frames):
            raise ValueError(  # not an empty extraction that looks like a finished one
                f"start={start_s:g} s is past the end of {video} ({reader.n_frames} frames "
                f"at {reader.fps:g} fps, {reader.n_frames / reader.fps:g} s): no frame to "
                "extract")
        with folder_lock(out_dir, "out_dir"):
            files, replaced = _extract_locked(reader, out_dir, identity, start_s, end_s, fps,
                                              out_size, pattern, verbose)
    finally:
        reader.close()
    if replaced and verbose:
        print(f"extract-frames: replaced {replaced} frames of an earlier extraction with "
              "other settings", file=sys.stderr)
    return files


#: the manifest of a folder of extracted (or rendered) frames
FRAMES_MANIFEST = ".spacp-frames.json"
#: the largest output rate, in multiples of the video's (above, frames would only repeat)
_MAX_OVERSAMPLING = 100
#: frames written between two updates of the manifest
RECORD_EVERY = 32


def _extract_locked(reader, out_dir, identity, start_s, end_s, fps, out_size, pattern,
                    verbose):
    """extract_frames under the folder's lock: the frames, and how many files of another
    extraction (proven spacp's by the manifest) were replaced or removed."""
    import sys  # stdlib, only for the progress stream

    record = OutputRecord(out_dir, FRAMES_MANIFEST, identity, "frame")
    times = []
    for k, t in _frame_times(start_s, end_s, fps):
        j = int(np.floor(t * reader.fps + 0.5))  # the nearest source frame
        if reader.n_frames is not None and j >= reader.n_frames:
            break
        if reader.n_frames is None and end_s is None and k >= 1_000_000:
            break  # (a video that reports no length and no --duration: bounded)
        times.append((k, t, j))
    # every output in the way is checked before any frame is written
    paths = [out_dir / pattern.format(k + 1) for k, _, _ in times]
    states = {}
    for path in paths:
        if path.exists() or path.is_symlink():
            states[path] = record.status(path)
            if states[path] == "foreign":
                raise ValueError(
                    f"{path} is in the way: a file that spacp did not extract (or that "
                    "changed since); move it away, or extract into another folder")
    remove_stale_temporaries(out_dir)
    files, batch, replaced = [], [], 0

    def flush():
        record.save()
        batch.clear()

    try:
        for (_k, t, j), path in zip(times, paths):
            state = states.get(path, "missing")
            if state != "keep":
                if not batch:  # the next files to write, recorded before they are written
                    window = paths[len(files):len(files) + RECORD_EVERY]
                    record.pending([q for q in window if states.get(q, "missing") != "keep"])
                frame = reader.read(j)
                if frame is None:
                    break  # the video ends before its reported length
                record.done(path, _write_frame(path, frame, out_size))
                replaced += state == "ours"
                batch.append(path)
                if len(batch) >= RECORD_EVERY:
                    flush()
            files.append(path)
            if verbose:
                print(f"\rextract-frames: {len(files)} frames ({t:.1f} s)", end="",
                      file=sys.stderr)
    except BaseException:
        record.save()  # (interrupted: the frames written so far are vouched for)
        raise
    if verbose:
        print(file=sys.stderr)
    # pending entries that were not written (the video ended early) are dropped
    names = {p.name for p in files}
    for name in [n for n, e in record.outputs.items() if "sha256" not in e and n not in names]:
        record.drop(name)
    if not record.same:  # frames of an earlier extraction with other settings: spacp's own
        for name in list(record.old):  # (proven by their hash) and not written now, removed
            path = out_dir / name
            if name not in names and record.removable(path):
                path.unlink()
                replaced += 1
    flush()
    return files, replaced


def _write_frame(path, bgr, out_size):
    if out_size is not None and (bgr.shape[1], bgr.shape[0]) != out_size:
        bgr = cv2.resize(bgr, out_size, interpolation=cv2.INTER_AREA)
    return write_image_hashed(path, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
