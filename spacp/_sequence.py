"""The two types every dataset of spacp is made of (public as :mod:`spacp.datasets`).

:class:`ImageSequence` is a read-only, lazily loaded list of equally sized uint8 RGB
frames; :class:`AlignedDataset` holds one such sequence per condition (season), frame ``i``
of every condition showing the same place.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ._display import encode_png, enlarge
from ._imaging import image_grid

__all__ = ["ImageSequence", "AlignedDataset"]


class _ArrayLoader:
    """Loader over an in-memory (n, H, W, 3) array (picklable, read-only views)."""

    def __init__(self, array):
        self.array = array

    def __call__(self, k):
        view = self.array[k]
        view.flags.writeable = False
        return view


class ImageSequence(Sequence):
    """A read-only sequence of uint8 RGB frames that loads each frame on access.

    Indexing with an integer returns one ``(H, W, 3)`` uint8 array; indexing with a slice,
    a list of integers or a boolean mask returns another :class:`ImageSequence` (nothing is
    loaded until a frame is asked for). ``np.asarray(sequence)`` stacks every frame into an
    ``(n, H, W, 3)`` array, which is only sensible for short sequences.

    Build one with :func:`spacp.datasets.load_sequence` (image files in a folder),
    :func:`spacp.datasets.make_route` (rendered frames) or :meth:`from_array`.

    Parameters
    ----------
    loader : callable
        ``loader(k)`` returns frame ``k`` of the underlying source as a uint8 RGB array.
        It must be picklable so that sequences can be sent to joblib workers.
    names : sequence of str
        A name for every frame of the source (its file name, for instance).
    image_shape : tuple of int
        ``(H, W, 3)``, the shape every frame has.
    indices : array_like of int, optional
        The frames of the source that this sequence shows, in order. Default: all.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.datasets import ImageSequence
    >>> frames = np.zeros((4, 8, 10, 3), dtype=np.uint8)
    >>> seq = ImageSequence.from_array(frames)
    >>> len(seq), seq.image_shape
    (4, (8, 10, 3))
    >>> len(seq[1:3]), seq[-1].shape
    (2, (8, 10, 3))
    """

    #: The ``(path, reason)`` of every file a loader left out (``on_error="skip"``).
    skipped = ()

    def __init__(self, loader, names, image_shape, indices=None):
        self._loader = loader
        self._names = tuple(names)
        self._image_shape = tuple(int(s) for s in image_shape)
        if indices is None:
            indices = np.arange(len(self._names))
        self._indices = np.asarray(indices, dtype=np.intp)

    @classmethod
    def from_array(cls, frames, names=None):
        """Wrap an ``(n, H, W, 3)`` uint8 array (not copied; frames are read-only views).

        Parameters
        ----------
        frames : ndarray of shape (n, H, W, 3) and dtype uint8
        names : sequence of str, optional
            Default ``"00000"``, ``"00001"``, ...

        Returns
        -------
        ImageSequence

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.datasets import ImageSequence
        >>> ImageSequence.from_array(np.zeros((2, 4, 4, 3), np.uint8)).names
        ('00000', '00001')
        """
        if isinstance(frames, np.ma.MaskedArray):  # np.asarray would drop the mask
            raise ValueError("frames is a masked array; pass frames.filled(value), or "
                             "frames.data for the values under the mask")
        if isinstance(frames, (list, tuple)):  # np.asarray would drop a frame's mask too
            for i, f in enumerate(frames):
                if isinstance(f, np.ma.MaskedArray):
                    raise ValueError(f"frames[{i}] is a masked array; pass frames[{i}]."
                                     "filled(value), or its .data for the values under the mask")
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
            raise ValueError(
                "frames must be a uint8 array of shape (n, H, W, 3), got dtype "
                f"{frames.dtype} and shape {frames.shape}"
            )
        if names is None:
            names = [f"{i:05d}" for i in range(len(frames))]
        if len(names) != len(frames):
            raise ValueError(f"{len(names)} names given for {len(frames)} frames")
        return cls(_ArrayLoader(frames), names, frames.shape[1:])

    @property
    def in_memory(self):
        """True if the frames are views of an array in memory (:meth:`from_array`), False if
        they are loaded from files or rendered on access. A parallel run sends a sequence
        that is not in memory to its workers as it is (cheap to send: they load the frames
        themselves), and the frames of one that is.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.datasets import ImageSequence
        >>> ImageSequence.from_array(np.zeros((2, 4, 4, 3), np.uint8)).in_memory
        True
        """
        return isinstance(self._loader, _ArrayLoader)

    @property
    def image_shape(self):
        """``(H, W, 3)``: the shape of every frame."""
        return self._image_shape

    @property
    def shape(self):
        """``(n, H, W, 3)``, as the stacked array would have."""
        return (len(self),) + self._image_shape

    @property
    def names(self):
        """The name of every frame (file names for folders), in order."""
        return tuple(self._names[k] for k in self._indices)

    def __len__(self):
        return len(self._indices)

    def __getitem__(self, index):
        if isinstance(index, (int, np.integer)):
            n = len(self)
            if not -n <= index < n:
                raise IndexError(f"frame index {index} out of range for {n} frames")
            return self._loader(int(self._indices[index]))
        try:
            sub = self._indices[index]
        except IndexError as exc:
            raise IndexError(f"invalid frame selection: {exc}") from None
        return type(self)(self._loader, self._names, self._image_shape, np.atleast_1d(sub))

    def __iter__(self):
        for k in self._indices:
            yield self._loader(int(k))

    def __array__(self, dtype=None, copy=None):
        out = np.empty(self.shape, dtype=np.uint8)
        for i, frame in enumerate(self):
            out[i] = frame
        return out if dtype is None else out.astype(dtype)

    def __repr__(self):
        h, w, _ = self._image_shape
        return f"ImageSequence({len(self)} frames of {h}x{w} RGB)"

    def _repr_png_(self):
        """A few frames spread over the sequence, side by side, labelled with their names
        (PNG bytes, as a notebook shows them; only those frames are loaded)."""
        picks = np.unique(np.linspace(0, len(self) - 1, min(4, len(self))).astype(int))
        cells = [enlarge(self[int(i)])[0] for i in picks]
        return encode_png(image_grid([cells], col_labels=[self.names[int(i)] for i in picks]))


def _as_sequence(condition, frames):
    """A condition's frames as an :class:`ImageSequence`: one as it is, or an
    ``(n, H, W, 3)`` uint8 array or a list (or tuple) of ``(H, W, 3)`` uint8 arrays wrapped
    (a list is stacked, an array is not copied); anything else, a masked array included, is
    refused naming the condition."""
    if not isinstance(condition, str):
        raise TypeError(f"condition names must be strings, got {condition!r}")
    if isinstance(frames, ImageSequence):
        return frames
    expected = (f"condition {condition!r}: expected an ImageSequence, an (n, H, W, 3) uint8 "
                "array or a list of (H, W, 3) uint8 arrays")
    if isinstance(frames, np.ma.MaskedArray):
        raise ValueError(f"condition {condition!r} is a masked array; pass frames.filled(value), "
                         "or frames.data")
    if isinstance(frames, np.ndarray):
        array = frames
    elif isinstance(frames, (list, tuple)):
        if not frames:
            raise ValueError(f"condition {condition!r} has no frames")
        for i, f in enumerate(frames):
            if isinstance(f, np.ma.MaskedArray):  # np.stack would drop the mask
                raise ValueError(f"condition {condition!r}: frame {i} is a masked array; "
                                 "pass frame.filled(value), or frame.data")
            if not isinstance(f, np.ndarray) or f.dtype != np.uint8 or f.ndim != 3 \
                    or f.shape[-1] != 3:
                got = (f"{f.dtype} array of shape {f.shape}" if isinstance(f, np.ndarray)
                       else type(f).__name__)
                raise ValueError(f"{expected}; frame {i}: {got}")
            if f.shape != frames[0].shape:
                raise ValueError(f"condition {condition!r}: frame {i} is {f.shape[0]}x"
                                 f"{f.shape[1]}, frame 0 {frames[0].shape[0]}x"
                                 f"{frames[0].shape[1]}")
        array = np.stack(frames)
    else:
        raise TypeError(f"{expected}; got {type(frames).__name__}")
    if array.dtype != np.uint8 or array.ndim != 4 or array.shape[-1] != 3:
        raise ValueError(f"{expected}; got {array.dtype} array of shape {array.shape}")
    return ImageSequence.from_array(array)


@dataclass(frozen=True, eq=False)
class AlignedDataset(Mapping):
    """Pixel-aligned frame sequences of one route under several conditions.

    Frame ``i`` of every condition shows the same place, ``places[i]``; it behaves as a
    read-only mapping from condition name to :class:`ImageSequence`.

    Attributes
    ----------
    sequences : dict of str to ImageSequence
        The frames of every condition, all of the same length and image size. An
        ``(n, H, W, 3)`` uint8 array (not copied: the frames are read-only views) or a list
        or tuple of ``(H, W, 3)`` uint8 arrays (stacked) given for a condition is wrapped by
        :meth:`ImageSequence.from_array`.
    places : ndarray of int, shape (n_frames,)
        The place index that frame ``i`` shows (in every condition).
    name : str
        A label for reports.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> route = make_route(n_frames=12, image_size=(32, 56), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> route.conditions, route.n_frames, route.image_shape
    (('summer', 'winter'), 12, (32, 56, 3))
    >>> route["winter"][3].dtype
    dtype('uint8')
    >>> int(route.ground_truth(tolerance=2)[5].sum())
    5
    """

    sequences: dict = field(default_factory=dict)
    places: np.ndarray = None
    name: str = ""

    def __post_init__(self):
        if not isinstance(self.sequences, Mapping):
            raise TypeError("an AlignedDataset needs a dict of condition names to frames, got "
                            f"{type(self.sequences).__name__}")
        if not self.sequences:
            raise ValueError("an AlignedDataset needs at least one condition, got an empty "
                             f"{type(self.sequences).__name__}")
        object.__setattr__(self, "sequences", {c: _as_sequence(c, s)
                                               for c, s in self.sequences.items()})
        lengths = {c: len(s) for c, s in self.sequences.items()}
        shapes = {c: s.image_shape for c, s in self.sequences.items()}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"conditions differ in their number of frames: {lengths}")
        if len(set(shapes.values())) != 1:
            raise ValueError(f"conditions differ in their image size: {shapes}")
        n = next(iter(lengths.values()))
        places = np.arange(n) if self.places is None else np.asarray(self.places)
        if places.shape != (n,):
            raise ValueError(f"places must have shape ({n},), got {places.shape}")
        object.__setattr__(self, "places", places)

    def __getitem__(self, condition):
        try:
            return self.sequences[condition]
        except KeyError:
            raise KeyError(
                f"no condition {condition!r}; this dataset has {list(self.sequences)}"
            ) from None

    def __iter__(self):
        return iter(self.sequences)

    def __len__(self):
        return len(self.sequences)

    @property
    def conditions(self):
        """The condition names, in order."""
        return tuple(self.sequences)

    @property
    def n_frames(self):
        """The number of frames of every condition."""
        return len(self.places)

    @property
    def image_shape(self):
        """``(H, W, 3)`` of every frame."""
        return next(iter(self.sequences.values())).image_shape

    def subset(self, index):
        """The same dataset restricted to some frames (a slice, indices, a mask, or one
        index: a dataset of that frame).

        Examples
        --------
        >>> from spacp.datasets import make_route
        >>> route = make_route(n_frames=10, image_size=(32, 56), random_state=0)
        >>> route.subset(slice(0, 4)).n_frames
        4
        >>> route.subset(3).places.tolist()
        [3]
        """
        if isinstance(index, (int, np.integer)) and not isinstance(index, (bool, np.bool_)):
            index = [index]  # a sequence's integer index gives a frame, not a sequence
        return AlignedDataset(
            {c: s[index] for c, s in self.sequences.items()},
            np.atleast_1d(self.places[index]),
            self.name,
        )

    def ground_truth(self, tolerance=5, query_places=None):
        """Boolean matrix of true matches, ``|place_query - place_database| <= tolerance``.

        Parameters
        ----------
        tolerance : int, default=5
            Frames either side that still count as the same place (the paper uses 5).
        query_places : array_like of int, optional
            Places of the queries; default the places of this dataset (database = queries).

        Returns
        -------
        ndarray of bool, shape (n_query, n_database)
        """
        q = self.places if query_places is None else np.asarray(query_places)
        return np.abs(q[:, None] - self.places[None, :]) <= tolerance

    def __repr__(self):
        h, w, _ = self.image_shape
        return (
            f"AlignedDataset({self.name!r}: {self.n_frames} frames of {h}x{w} RGB, "
            f"conditions {list(self.conditions)})"
        )

    def _repr_png_(self):
        """A few places (rows) under every condition (columns): PNG bytes, as a notebook
        shows them; only those frames are loaded."""
        picks = np.unique(np.linspace(0, self.n_frames - 1, min(4, self.n_frames)).astype(int))
        rows = [[enlarge(self[c][int(i)])[0] for c in self.conditions] for i in picks]
        return encode_png(image_grid(rows, col_labels=list(self.conditions),
                                     row_labels=[f"place {self.places[int(i)]}" for i in picks]))

