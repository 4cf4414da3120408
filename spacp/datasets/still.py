"""Still frames: where the camera does not move, so that appearance cannot tell a frame's place
from its neighbours'.

A train standing at a station films the same scene for minutes, and a dark tunnel gives
black frames: in either stretch the frames are (nearly) the same image, and a matcher's
best match among them is decided by chance, while the ground truth still asks for the frame
within 5 of the query. No appearance method, with prediction or without, can be right
there. On the Nordland 64x32 frames of the docs' tables (frames 17-1799, fetched with
`spacp fetch nordland`) 262 of 1,783 frames are still in summer or in
winter (196 of the first half's 891, 66 of the second half's 892), and they hold most of
what direct matching gets wrong on the first half (docs/experiments.md). The paper leaves
the station stop of its stretch out ("200 unused frames between"); :func:`still_frames`
finds such frames in any sequence, so that an evaluation can report the moving frames
apart.
"""

import numbers
from collections.abc import Iterable, Mapping

import numpy as np

from .._io import check_image_pixels
from .._pixels import to_uint8
from .._preprocess import still_flags
from .._sequence import AlignedDataset
from .._validation import check_image, check_size

__all__ = ["still_frames"]


def _one_size(frames, label):
    """The frames as uint8, checked one by one; a frame of another size than the first is
    refused (one camera's sequence has one size: thumbnails of two sizes would compare
    resampled scenes)."""
    first = None
    for i, frame in enumerate(frames):
        image = to_uint8(check_image(frame, i, label))
        if first is None:
            first = image.shape[:2]
        elif image.shape[:2] != first:
            where = f"{label}: frame" if label else "frame"
            raise ValueError(f"{where} {i} is {image.shape[0]}x{image.shape[1]}, frame 0 "
                             f"{first[0]}x{first[1]}: a sequence's frames must share one size")
        yield image


def still_frames(data, threshold=2.0, size=(32, 64)):
    """Which frames show (nearly) the same image as the frame before them.

    A frame is still when the mean absolute difference between its grey thumbnail and the
    previous frame's is below ``threshold`` grey levels (of 255) in some condition; the
    thumbnails are SeqSLAM's (``size``, area interpolation, before patch normalisation). The
    first frame of a stop (the arrival) is not still, so that every stop keeps one frame.
    On those Nordland frames consecutive moving frames differ by 27.5 (summer) and 32.4
    (winter) grey levels at the median, 95 % of them by more than 10; the still ones by 0.35
    and 0.63 at the median (a train slowly leaving or reaching a stop lies between: 16
    summer and 42 winter frames from 2 to 5).

    Parameters
    ----------
    data : AlignedDataset, mapping of str to sequence of images, or sequence of images
        Aligned conditions (a frame is still when it is still in any of them; a mapping
        ``{condition: frames}`` is read the same way), or one sequence (an iterator is
        read once, frame by frame).
    threshold : float, default=2.0
        Mean absolute grey difference (0-255) below which a frame counts as still.
    size : (int, int), default=(32, 64)
        ``(height, width)`` of the thumbnails compared.

    Returns
    -------
    ndarray of bool, shape (n_frames,)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.datasets import still_frames
    >>> rng = np.random.default_rng(0)
    >>> frames = [rng.integers(0, 256, (32, 64), dtype=np.uint8) for _ in range(3)]
    >>> frames.insert(2, frames[1].copy())      # the train stops for a frame
    >>> still_frames(frames).tolist()
    [False, False, True, False]
    """
    if (not isinstance(threshold, numbers.Real) or isinstance(threshold, bool)
            or not np.isfinite(threshold) or threshold < 0):
        raise ValueError(f"threshold must be a number >= 0 (grey levels of 255), got "
                         f"{threshold!r}")
    height, width = check_size(size, "size")
    check_image_pixels(width, height, f"size={size!r}")
    if isinstance(data, AlignedDataset):
        sequences = [(f"condition {c!r}", data[c]) for c in data.conditions]
    elif isinstance(data, Mapping):  # {condition: frames}, as load_aligned's mapping
        if not data:
            raise ValueError("data is an empty mapping: expected {condition: frames}")
        sequences = [(f"condition {c!r}", frames) for c, frames in data.items()]
    elif isinstance(data, (str, bytes)) or not isinstance(data, Iterable):
        raise ValueError(f"data must be an AlignedDataset, a mapping {{condition: frames}} "
                         f"or a sequence of images, got {type(data).__name__}")
    else:  # a sequence, an array of frames, or an iterator (read once, frame by frame)
        sequences = [(None, data)]
    flags = {}
    for label, frames in sequences:
        if isinstance(frames, (str, bytes)) or not isinstance(frames, Iterable):
            raise ValueError(f"{label or 'data'} must be a sequence of images, got "
                             f"{type(frames).__name__}")
        if isinstance(frames, np.ndarray) and frames.ndim < 3:
            raise ValueError(f"{label or 'data'} must be a sequence of images, got an "
                             f"array of shape {frames.shape}")
        flags[label] = still_flags(_one_size(frames, label), threshold, size)
    lengths = {label: len(f) for label, f in flags.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError("aligned conditions must hold the same number of frames, got "
                         + ", ".join(f"{label}: {n}" for label, n in lengths.items()))
    return np.logical_or.reduce(list(flags.values()))
