"""Frames from image folders, loaded lazily and checked with errors that name the file."""

import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path

from .._io import IMAGE_SUFFIXES, NOTES, ImageReadError, decode_image
from .._sequence import AlignedDataset, ImageSequence

__all__ = ["load_sequence", "load_aligned"]

_CHECKS = ("all", "first")


def _natural_key(name):
    """Numbers (runs of ASCII digits) compared as numbers, the rest case-folded, and the
    name itself last, so that names the first two tie (``img9``, ``img09``) keep one order
    on every machine."""
    parts = re.split(r"([0-9]+)", name)
    return [int(part) if i % 2 else part.lower() for i, part in enumerate(parts)], name


class _FileLoader:
    """Reads frame ``k`` from its file on access, checking its size (picklable)."""

    def __init__(self, paths, image_shape):
        self.paths = paths
        self.image_shape = image_shape

    def __call__(self, k):
        image, _ = decode_image(self.paths[k])
        if image.shape != self.image_shape:
            raise ImageReadError(
                f"{self.paths[k]} is {image.shape[1]}x{image.shape[0]} pixels; every frame "
                f"of its sequence is {self.image_shape[1]}x{self.image_shape[0]}"
            )
        image.flags.writeable = False
        return image


def _list_images(folder):
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"image folder {folder} does not exist or is not a folder")
    # every entry named as an image: a broken link, a folder or a special file is read (and
    # named as unreadable), not left out, which would shift every frame after it
    files = [
        p for p in folder.iterdir()
        if not p.name.startswith(".") and p.suffix.lower() in IMAGE_SUFFIXES
    ]
    if not files:
        raise ValueError(
            f"image folder {folder} holds no images (looked for {', '.join(IMAGE_SUFFIXES)})"
        )
    return sorted(files, key=lambda p: _natural_key(p.name))


def load_sequence(folder, *, check="all", on_error="raise"):
    """The images of a folder as a lazily loaded :class:`ImageSequence`, in natural order.

    Files are ordered by their names with numbers compared as numbers (``img2.png`` before
    ``img10.png``); hidden files and files that are not images are ignored. Every frame is
    returned as uint8 RGB: grey images are promoted to RGB, alpha dropped and 16-bit images
    scaled to 8 bits (a warning says so once per sequence). Pixels are taken as stored: an
    EXIF orientation tag is not applied (as scikit-image's ``imread`` does not), so frames
    recorded by one fixed camera keep the alignment they were recorded with. A file whose
    header declares more than ``SPACP_MAX_IMAGE_PIXELS`` pixels (an environment variable;
    default 100 million) is refused as unreadable before it is decoded.

    Parameters
    ----------
    folder : str or path
    check : {"all", "first"}, default="all"
        ``"all"`` decodes every image once now (one at a time, nothing is kept) so that an
        unreadable or differently sized file is reported before any work starts;
        ``"first"`` reads only the first image now and checks every other when it is
        loaded. Either way, frames are loaded again when accessed.
    on_error : {"raise", "skip"}, default="raise"
        What an unreadable, truncated or differently sized file does: raise an error that
        names it, or (reading every file now) leave it out with a warning, recorded in the
        sequence's ``skipped`` (``(path, reason)`` pairs).

    Returns
    -------
    ImageSequence

    Raises
    ------
    FileNotFoundError
        If the folder does not exist.
    ValueError
        If the folder holds no images, or an image cannot be read or differs in size
        (the message names the file).

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_sequence
    >>> folder = tempfile.mkdtemp()
    >>> for i in (1, 2, 10):
    ...     write_image(f"{folder}/frame{i}.png", np.full((6, 8, 3), i, np.uint8))
    >>> seq = load_sequence(folder)
    >>> seq.names, int(seq[2][0, 0, 0])
    (('frame1.png', 'frame2.png', 'frame10.png'), 10)
    """
    paths, shape, bad, notes = _scan(folder, check, on_error)
    for note in sorted(notes):
        warnings.warn(f"images in {folder}: {NOTES[note]}", UserWarning, stacklevel=2)
    return _sequence(paths, shape, bad, {p for p, _, _ in bad})


_ON_ERROR = ("raise", "skip")


def _scan(folder, check, on_error):
    """The image files of a folder, their common shape, the unreadable ones (position,
    path, reason) and the conversion notes. ``on_error="skip"`` reads every file."""
    if check not in _CHECKS:
        raise ValueError(f"check must be one of {_CHECKS}, got {check!r}")
    if on_error not in _ON_ERROR:
        raise ValueError(f"on_error must be one of {_ON_ERROR}, got {on_error!r}")
    paths = _list_images(folder)
    to_read = paths if (check == "all" or on_error == "skip") else paths[:1]
    shape, first, bad, notes = None, None, [], set()
    for pos, path in enumerate(to_read):
        try:
            image, more = decode_image(path)
            if shape is not None and image.shape != shape:
                raise ImageReadError(
                    f"{path} is {image.shape[1]}x{image.shape[0]} pixels but {first.name} "
                    f"(the first image of {folder}) is {shape[1]}x{shape[0]}: every frame "
                    "of a sequence must have the same size")
        except ImageReadError as exc:
            if on_error == "raise":
                raise
            bad.append((pos, path, str(exc)))
            warnings.warn(f"skipped {path}: {exc}", UserWarning, stacklevel=3)
            continue
        if shape is None:
            shape, first = image.shape, path
        notes.update(more)
    if shape is None:
        raise ImageReadError(f"no image in {folder} could be read")
    return paths, shape, bad, notes


def _sequence(paths, shape, skipped, drop):
    keep = [i for i in range(len(paths)) if i not in drop]
    seq = ImageSequence(_FileLoader(tuple(paths), shape), [p.name for p in paths], shape,
                        indices=keep)
    seq.skipped = tuple((str(path), reason) for _, path, reason in skipped)
    return seq


def load_aligned(folders, *, check="all", name="", on_error="raise"):
    """Pixel-aligned sequences of several conditions from one folder per condition.

    Frame ``i`` of every folder (in natural filename order) must show the same place:
    all folders must hold the same number of images of the same size.

    Parameters
    ----------
    folders : path, or mapping of str to path
        ``{condition: folder}``, e.g. ``{"summer": ".../summer", "winter": ".../winter"}``,
        or one folder whose sub-folders are the conditions (named after them).
    check : {"all", "first"}, default="all"
        As in :func:`load_sequence`.
    name : str, optional
        A label for reports.
    on_error : {"raise", "skip"}, default="raise"
        As in :func:`load_sequence`; a frame skipped in one condition is left out of every
        condition (alignment is by position), and each sequence's ``skipped`` says why.

    Returns
    -------
    AlignedDataset

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_aligned
    >>> root = tempfile.mkdtemp()
    >>> for season in ("summer", "winter"):
    ...     for i in range(3):
    ...         write_image(f"{root}/{season}/{i:05d}.png", np.zeros((6, 8, 3), np.uint8))
    >>> load_aligned({"summer": f"{root}/summer", "winter": f"{root}/winter"}).n_frames
    3
    """
    if isinstance(folders, (str, os.PathLike)):
        root = Path(folders)
        if not root.is_dir():
            raise FileNotFoundError(f"no folder {root}")
        subs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
        if not subs:
            raise ValueError(f"{root} has no sub-folders: expected one folder of frames per "
                             "condition (such as summer/ and winter/)")
        folders = {p.name: p for p in subs}
        name = name or root.name
    if not isinstance(folders, Mapping) or not folders:
        raise ValueError("folders must be a folder of condition sub-folders or a non-empty "
                         "mapping {condition: folder}")
    if on_error == "skip":
        scans = {str(c): _scan(f, check, on_error) for c, f in folders.items()}
        n_files = {c: len(s[0]) for c, s in scans.items()}
        if len(set(n_files.values())) != 1:
            raise ValueError(
                "aligned conditions must hold the same number of images, got "
                + ", ".join(f"{c}: {n} in {folders[c]}" for c, n in n_files.items()))
        drop = {pos for s in scans.values() for pos, _, _ in s[2]}
        sequences = {}
        for c, (paths, shape, bad, notes) in scans.items():
            own = {pos for pos, _, _ in bad}
            others = [(pos, paths[pos], "left out: its frame is unreadable in another "
                       "condition") for pos in sorted(drop - own)]
            sequences[c] = _sequence(paths, shape, bad + others, drop)
            for note in sorted(notes):
                warnings.warn(f"images in {folders[c]}: {NOTES[note]}", UserWarning,
                              stacklevel=2)
    else:
        sequences = {str(c): load_sequence(f, check=check) for c, f in folders.items()}
    counts = {c: len(s) for c, s in sequences.items()}
    if len(set(counts.values())) != 1:
        raise ValueError(
            "aligned conditions must hold the same number of images, got "
            + ", ".join(f"{c}: {n} in {folders[c]}" for c, n in counts.items())
        )
    sizes = {c: s.image_shape for c, s in sequences.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(
            "aligned conditions must have the same image size, got "
            + ", ".join(f"{c}: {s[1]}x{s[0]} in {folders[c]}" for c, s in sizes.items())
        )
    return AlignedDataset(sequences, None, name)
