"""The one place where user input is checked and normalised.

Images enter spacp as uint8, uint16 or float arrays in [0, 1], grey ``(H, W)`` or colour
``(H, W, 3)``; they are checked here, once, at the public edge, and converted (to float32
RGB in [0, 1], Lab or uint8) in :mod:`spacp._pixels`. Nothing here modifies what the caller
passed.
"""

import numbers
import os
import re
from collections.abc import Sequence

import numpy as np
from sklearn.utils._param_validation import Interval, validate_parameter_constraints
from sklearn.utils.validation import check_memory, validate_data

from ._sequence import ImageSequence
from .types import Segmentation

_INTEGERS = (np.dtype(np.uint8), np.dtype(np.uint16))


class RealInterval(Interval):
    """``Interval(numbers.Real, ...)`` that refuses bools: ``True`` is a switch, not the
    number 1 (a parameter such as ``source_share=True`` would otherwise silently be 1).
    Only ints and floats, Python's or numpy's, are numbers here: another ``numbers.Real``
    (``fractions.Fraction``) is refused as a value of a wrong type is, where scikit-learn's
    interval check would fail on it with a TypeError from ``np.isnan``."""

    def __init__(self, left, right, *, closed):
        super().__init__(numbers.Real, left, right, closed=closed)

    def is_satisfied_by(self, val):
        return (isinstance(val, (numbers.Integral, float, np.floating))
                and not isinstance(val, (bool, np.bool_)) and super().is_satisfied_by(val))


class IntInterval(Interval):
    """``Interval(numbers.Integral, ...)`` that refuses bools, as :class:`RealInterval`
    does (``n_neighbors=True`` is not one neighbour)."""

    def __init__(self, left, right, *, closed):
        super().__init__(numbers.Integral, left, right, closed=closed)

    def is_satisfied_by(self, val):
        return not isinstance(val, (bool, np.bool_)) and super().is_satisfied_by(val)


#: the ``random_state`` constraint of every estimator: scikit-learn's ("random_state"),
#: without bools (``random_state=True`` had silently been seed 1)
RANDOM_STATE_CONSTRAINT = [IntInterval(0, 2**32 - 1, closed="both"), np.random.RandomState,
                           None]

def fitted_constraints(estimator):
    """The parameter constraints a fitted estimator (or a model file) is held to: its
    own, with the wider ones of earlier versions where ``fit`` has since narrowed them
    (``_spacp_constraints_before``): a model fitted then holds values that mattered only
    to its fit (``depth=70``, ``random_state=True``), and keeps working."""
    constraints = getattr(estimator, "_parameter_constraints", None)
    if not constraints:
        return constraints
    return {**constraints, **getattr(estimator, "_spacp_constraints_before", {})}


def validate_fitted_params(estimator):
    """``estimator._validate_params()`` as :func:`fitted_constraints` holds a fitted one:
    what a method after ``fit`` checks (``set_params`` after fit included)."""
    constraints = fitted_constraints(estimator)
    if constraints:
        validate_parameter_constraints(constraints, estimator.get_params(deep=False),
                                       type(estimator).__name__)


#: the ``n_jobs`` constraint of every estimator: joblib's meaning, 0 excluded (it has none),
#: and no bool (``n_jobs=True`` is not one job)
N_JOBS_CONSTRAINT = [IntInterval(None, -1, closed="right"), IntInterval(1, None, closed="left"),
                     None]


def _describe(index, name=None, kind="image"):
    where = f"the {kind}" if index is None else f"{kind} {index}"
    return where if name is None else f"{where} ({name})"


def _exact(value):
    """A short form of a float that still shows its every digit that matters (so that
    1.0000001 is not printed as 1)."""
    short = f"{value:g}"
    if float(short) == value:
        return short
    # all its digits: a Python float's, or a long double's that no Python float holds
    return repr(float(value)) if float(value) == value else str(value)


def refuse_masked(array, where):
    """Refuse a masked array (``numpy.ma``): spacp uses every pixel, and numpy's conversions
    drop the mask silently, so the caller chooses what stands under it."""
    if isinstance(array, np.ma.MaskedArray):
        raise ValueError(f"{where} is a masked array; spacp uses every pixel: pass it "
                         "filled (.filled(value)), or its .data for the values under the mask")


def check_image(image, index=None, name=None, kind="image"):
    """Check one image; return it as an ndarray (not copied, unless its byte order is not
    the machine's: then a native copy; a subclass other than a memmap, np.matrix say, as a
    plain ndarray view of it).

    Accepts uint8, uint16 and float images (float values must lie in [0, 1]), grey
    ``(H, W)``, ``(H, W, 1)`` or RGB ``(H, W, 3)``. Raises a ValueError that names the
    image index (and its file, when ``name`` gives it) and the problem; ``kind`` is what
    the message calls it (``"frame"`` for a stream's).
    """
    where = _describe(index, name, kind)
    refuse_masked(image, where)
    if isinstance(image, np.ndarray) and type(image) is not np.ndarray \
            and not isinstance(image, np.memmap):
        # np.matrix (which stays 2-D whatever is indexed) and other subclasses: the plain
        # array they hold (a view, not a copy)
        image = image.view(np.ndarray)
    if not isinstance(image, np.ndarray):
        try:
            image = np.asarray(image)
        except Exception as exc:  # ragged lists and other non-arrays
            raise ValueError(f"{where} is not an array: {exc}") from None
    if image.ndim == 3 and image.shape[2] == 4:
        raise ValueError(f"{where} has 4 channels (RGBA?); pass RGB (H, W, 3) or grey (H, W)")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3))):
        raise ValueError(
            f"{where} has shape {image.shape}; expected grey (H, W) or RGB (H, W, 3)"
        )
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f"{where} is {image.shape[1]}x{image.shape[0]} pixels; too small "
                         "(at least 2x2)")
    if image.dtype.kind in "uif" and not image.dtype.isnative:
        image = image.astype(image.dtype.newbyteorder("="))  # big-endian files, say
    if image.dtype in _INTEGERS:
        return image
    if image.dtype.kind == "f":
        _check_float_values(image, where, " (or pass uint8 / uint16)")
        return image
    if image.dtype == bool:
        raise ValueError(f"{where} is boolean; pass uint8, uint16 or float in [0, 1]")
    raise ValueError(f"{where} has dtype {image.dtype}; expected uint8, uint16 or float in [0, 1]")


def is_list_like(X):
    """Whether ``X`` can be a list of spacp's objects (segmentations, word maps): an
    iterable, not a string, a dict or an array of numbers (an object array is one)."""
    return (hasattr(X, "__iter__") and not isinstance(X, (str, bytes, dict))
            and not (isinstance(X, np.ndarray) and X.dtype != object))


def check_segmentation(segmentation, index=None):
    """The image of a segmentation checked as :func:`check_image` checks one (a
    segmentation made by hand, ``Segmentation.from_labels``, keeps its image as given), and
    of the size of its labels; returns the checked image."""
    if not isinstance(segmentation, Segmentation):
        raise ValueError(f"{'the segmentation' if index is None else f'segmentation {index}'} "
                         f"is a {type(segmentation).__name__}, not a Segmentation: pass the "
                         "output of SuperpixelSegmenter.transform (or spacp.segmentation.segment)")
    image = check_image(segmentation.image, index)
    if image.shape[:2] != segmentation.labels.shape:
        (h, w), (lh, lw) = image.shape[:2], segmentation.labels.shape
        raise ValueError(f"{_describe(index)} is {w}x{h} pixels but its labels {lw}x{lh}: a "
                         "segmentation labels every pixel of its image")
    return image


def check_float_rgb(image, labels_shape, name="image"):
    """A float RGB image in [0, 1] of the size of a segmentation's labels (what the
    low-level patch functions take), as contiguous float32; anything else refused naming
    ``name``."""
    refuse_masked(image, f"the {name}")
    try:
        image = np.asarray(image)
    except Exception as exc:  # ragged lists and other non-arrays, as check_image says
        raise ValueError(f"the {name} is not an array: {exc}") from None
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype.kind != "f":
        raise ValueError(f"the {name} must be a float RGB array of shape (H, W, 3) in [0, 1], "
                         f"got {image.dtype} of shape {image.shape}")
    if image.shape[:2] != tuple(labels_shape):
        raise ValueError(f"the {name} is {image.shape[1]}x{image.shape[0]} pixels but the "
                         f"segmentation's labels {labels_shape[1]}x{labels_shape[0]}")
    _check_float_values(image, f"the {name}")
    return np.ascontiguousarray(image, np.float32)


def _check_float_values(image, where, other=""):
    """A float image's pixels finite and in [0, 1]; else a ValueError naming ``where`` and
    the first NaN or inf pixel, or the range found (``other``: what else the caller
    takes, appended to the message)."""
    finite = np.isfinite(image)
    if not finite.all():
        bad = np.argwhere(~finite)[0]
        raise ValueError(f"{where} has NaN or inf pixels (first at row {bad[0]}, column {bad[1]})")
    lo, hi = image.min(), image.max()  # compared in the image's dtype (a long double's
    if lo < 0.0 or hi > 1.0:           # 1 + eps is no Python float above 1)
        raise ValueError(f"{where} is float with values in [{_exact(lo)}, {_exact(hi)}]; float "
                         f"images must lie in [0, 1]{other}")


def is_single_image(images):
    """True if ``images`` is one image rather than a collection of images.

    One image is a 2-D array, or a 3-D array with 1 or 3 channels last; a list, a tuple,
    an :class:`~spacp.datasets.ImageSequence` or a 4-D array is a collection.
    """
    if isinstance(images, np.ndarray):
        return images.ndim == 2 or (images.ndim == 3 and images.shape[2] in (1, 3, 4))
    return False


class _CheckedSequence(Sequence):
    """An ImageSequence whose frames are checked when loaded, so that a long sequence is
    never in memory at once (every frame has the sequence's size, so only values are
    checked). Slices and selections stay lazy; ``frames`` (the caller's frame number of
    every frame, None: 0, 1, ...) keeps the frame numbers of error messages those of the
    caller's sequence."""

    def __init__(self, sequence, frames=None):
        self.sequence = sequence
        self.frames = np.arange(len(sequence)) if frames is None else np.asarray(frames)
        self.image_shape = sequence.image_shape
        self._names = None  # the frames' names, read once (for error messages)

    @property
    def loads_cheaply_elsewhere(self):
        """True if sending the sequence to a worker costs little (it loads frames from
        files or renders them), False for a sequence over an in-memory array."""
        return not self.sequence.in_memory

    def __len__(self):
        return len(self.sequence)

    def __getitem__(self, index):
        if isinstance(index, slice):
            if index.step not in (None, 1):
                return [self[i] for i in range(*index.indices(len(self)))]
            return _CheckedSequence(self.sequence[index], self.frames[index])
        if index < 0:
            index += len(self)
        if self._names is None:
            self._names = tuple(getattr(self.sequence, "names", ()))
        return check_image(self.sequence[index], int(self.frames[index]),
                           self._names[index] if self._names else None)

    def select(self, indices):
        """The frames at ``indices`` (an int array), lazy, their frame numbers kept."""
        return _CheckedSequence(self.sequence[indices], self.frames[indices])


def select_images(images, indices):
    """The images at ``indices`` of a checked collection (a list, or a lazy sequence that
    stays lazy and keeps its frame numbers for error messages)."""
    if isinstance(images, _CheckedSequence):
        return images.select(np.asarray(indices, np.int64))
    return [images[i] for i in indices]


def check_images(images, name="images"):
    """Check a collection of images (or one image); return a list and whether it was single.

    Returns
    -------
    images : list of ndarray, or a lazy sequence
        The checked images (views, never copies); an ImageSequence stays lazy: its frames
        are loaded and checked when accessed.
    single : bool
        True if a single image was passed (the caller then returns a single result).
    """
    if is_single_image(images):
        return [check_image(images)], True
    if isinstance(images, np.ndarray):
        refuse_masked(images, name)
        if images.ndim != 4:
            raise ValueError(
                f"{name} has shape {images.shape}: pass one image (H, W) or (H, W, 3), or a "
                "list of images / an (n, H, W, 3) array"
            )
        seq = list(images)
    elif isinstance(images, ImageSequence):
        if len(images) == 0:
            raise ValueError(f"{name} is empty: at least one image is needed")
        return _CheckedSequence(images), False  # lazy: frames load (and are checked) on access
    elif isinstance(images, Sequence) and not isinstance(images, (str, bytes)):
        seq = images
    else:
        raise ValueError(
            f"{name} must be an image array or a list of images, got {type(images).__name__}"
        )
    if len(seq) == 0:
        raise ValueError(f"{name} is empty: at least one image is needed")
    try:
        return [check_image(im, i) for i, im in enumerate(seq)], False
    except ValueError as exc:  # which collection: fit's X or y ("image 1" named neither)
        if name == "images":
            raise
        raise ValueError(f"{name}: {exc}") from None


def as_memory(memory):
    """A joblib.Memory from None, a folder (str or path) or a Memory-like object."""
    if isinstance(memory, (str, os.PathLike)):
        memory = os.fspath(memory)
        if os.path.exists(memory) and not os.path.isdir(memory):
            raise ValueError(f"memory={memory!r} is a file; give a folder for the cache")
    return check_memory(memory)


def patches_in_unit_range(patches, tol=1e-3):
    """Whether a patch table (means of pixels in [0, 1]) is finite and lies in [0, 1],
    float32 rounding aside: a model file's NaN, 1e30 or -1 would paint saturated
    superpixels, silently."""
    return bool(patches.size == 0 or (np.isfinite(patches).all() and patches.min() >= -tol
                                      and patches.max() <= 1 + tol))


def validate_descriptor_array(estimator, X, *, reset, finite):
    """A 2-D array of real descriptors through scikit-learn's own validation
    (``validate_data``: shapes, dtypes, sparse and complex input, empty data, and the
    ``n_features_in_`` of ``fit`` kept or checked), as float32 or float64."""
    return validate_data(estimator, X, reset=reset, dtype=[np.float64, np.float32],
                         ensure_all_finite=finite)


def check_size(value, name):
    """``(height, width)`` of positive integers from a parameter, or a ValueError naming it."""
    if (not isinstance(value, (tuple, list)) or len(value) != 2
            or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in value)
            or min(value) < 1):
        raise ValueError(f"{name} must be (height, width), two positive integers, got {value!r}")
    return int(value[0]), int(value[1])


def check_image_shape(image_shape):
    """``(H, W)`` of an ``(H, W)`` or ``(H, W, C)`` frame shape, or a ValueError naming
    ``image_shape``."""
    if isinstance(image_shape, np.ndarray) and image_shape.ndim != 1:
        raise ValueError(f"image_shape must be (H, W) or (H, W, C), got an array of shape "
                         f"{image_shape.shape}: pass the image's .shape")
    shape = tuple(image_shape) if isinstance(image_shape, (tuple, list, np.ndarray)) else None
    if (shape is None or len(shape) not in (2, 3)
            or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool)
                       for v in shape) or min(shape) < 1):
        raise ValueError("image_shape must be (H, W) or (H, W, C), positive integers, got "
                         f"{image_shape!r}")
    return int(shape[0]), int(shape[1])


def parse_size(value, name="size"):
    """``(height, width)`` of a frame size written ``"WIDTHxHEIGHT"`` (as 854x480, the way
    video tools and the paper write frame sizes): the one order of every size spacp reads
    from text. A portrait size is taken for the other order and refused, naming both
    readings (the frames of a train ride are landscape)."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(value))
    if not m:
        raise ValueError(f"{name} must be WIDTHxHEIGHT such as 854x480, got {value!r}")
    width, height = int(m.group(1)), int(m.group(2))
    if width < 1 or height < 1:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if height > width:
        raise ValueError(f"{name} {value!r} reads as {width} wide and {height} tall; sizes are "
                         f"WIDTHxHEIGHT and frames landscape: did you mean {height}x{width}?")
    return height, width


def image_shapes(images):
    """The shape of every image of a checked collection, without loading a lazy one."""
    if isinstance(images, _CheckedSequence):
        return [tuple(images.image_shape)] * len(images)
    return [im.shape for im in images]


#: the most bins a Lab channel's histogram takes (8-bit images have no more levels)
MAX_COLOR_BINS = 256
#: the largest descriptor block weight: the blocks are of order 1, and only the weights'
#: ratios matter, so a larger one only brings float32 squares nearer overflow
MAX_DESCRIPTOR_WEIGHT = 1e6


def _is_number(value):
    return (isinstance(value, (numbers.Integral, float, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def check_descriptor_params(color_bins, texture, include_y, weights):
    """The descriptor's parameters checked (``describe`` and ``SuperpixelDescriptor``):
    returns the weights as a tuple of 3 floats."""
    if color_bins is not None and (not isinstance(color_bins, numbers.Integral)
                                   or isinstance(color_bins, (bool, np.bool_))
                                   or not 0 <= color_bins <= MAX_COLOR_BINS):
        raise ValueError(f"color_bins must be None or an int from 0 to {MAX_COLOR_BINS}, got "
                         f"{color_bins!r}")
    if not (texture is None or (isinstance(texture, str) and texture in ("usurf", "sift"))):
        raise ValueError(f"texture must be 'usurf', 'sift' or None, got {texture!r}")
    if not isinstance(include_y, (bool, np.bool_)):
        raise ValueError(f"include_y must be True or False, got {include_y!r}")
    ok = (isinstance(weights, (tuple, list, np.ndarray)) and np.ndim(weights) == 1
          and len(weights) == 3 and all(_is_number(w) for w in weights))
    w = np.asarray(weights, dtype=np.float64) if ok else None
    if not ok or not np.isfinite(w).all() or (w < 0).any() or (w > MAX_DESCRIPTOR_WEIGHT).any():
        raise ValueError(f"weights must be 3 numbers from 0 to {MAX_DESCRIPTOR_WEIGHT:g} "
                         f"(colour, texture, y), got {weights!r}")
    on = [bool(color_bins), texture is not None, bool(include_y)]
    if not any(on):
        raise ValueError("every descriptor block is switched off: nothing to describe")
    # the descriptors are float32: a weight below its smallest normal number underflows
    if not any(w[k] >= np.finfo(np.float32).tiny for k in range(3) if on[k]):
        raise ValueError(f"weights={weights!r} give every block that is on the weight 0: every "
                         f"descriptor would be 0 (one word)")
    return tuple(float(x) for x in w)
