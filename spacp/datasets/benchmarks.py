"""The field's dataset layouts: VPR-Bench, VPR_Tutorial, and folders with a CSV of
positions. Each loader gives lazy :class:`ImageSequence` s (the same validation and errors
as :func:`load_aligned`) and a :class:`~spacp.metrics.GroundTruth`.

VPR-Bench's ``ground_truth_new.npy`` is an object array, that is a pickle inside ``.npy``;
:func:`read_vpr_bench_ground_truth` reads it without running code from it: its unpickler
admits only what such a file holds (NumPy arrays, their dtypes and scalars; lists and
integers are pickle's own), each through spacp's own stand-in (no NumPy constructor is
called with what the file says: the arrays are built from their items or bytes once
those are checked against the shape and dtype), and anything else (a function to call, a
class to build) is an error naming the file.
"""

import csv
import io
import lzma
import math
import os
import pickle
import pickletools
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .._ground_truth import GroundTruth, check_radius
from .folders import load_sequence

__all__ = ["load_vpr_bench", "load_vpr_tutorial", "load_with_positions",
           "read_vpr_bench_ground_truth"]


class _Refused(pickle.UnpicklingError):
    """A global or a reference a ground-truth file never holds."""


# The dtypes a ground-truth file's arrays may have, by numpy's name: objects (the rows),
# integers and booleans (the positives; floats only for an empty row, as np.array([]) is).
_DTYPES = {name: np.dtype(name) for name in
           ("O", "bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32",
            "uint64", "float32", "float64")}
_DTYPE_CODES = {"O": "O", "O8": "O", "O4": "O", "b1": "bool", "i1": "int8", "i2": "int16",
                "i4": "int32", "i8": "int64", "u1": "uint8", "u2": "uint16", "u4": "uint32",
                "u8": "uint64", "f4": "float32", "f8": "float64"}
_MAX_DEPTH = 8  # lists within lists within a row: VPR-Bench's hold two levels


class _DtypeName:
    """What ``numpy.dtype(code, align, copy)`` builds in a ground-truth file: the name of
    one of ``_DTYPES`` and the byte order the pickle's state gives it, nothing numpy made
    (a dtype whose state a pickle set can say it holds objects and not hold them: numpy
    then reads the file's bytes as pointers). :meth:`dtype` gives numpy's own dtype."""

    __slots__ = ("_set", "name", "order")

    def __init__(self, code, align=False, copy=False):
        if not isinstance(code, str) or code not in _DTYPE_CODES:
            raise _Refused(f"an array of dtype {code!r}")
        self.name, self.order, self._set = _DTYPE_CODES[code], "=", False

    def __setstate__(self, state):  # (version, byte order, subarray, names, fields, ...)
        if (self._set or not isinstance(state, tuple) or len(state) not in (8, 9)
                or state[1] not in ("<", ">", "|", "=") or any(x is not None
                                                              for x in state[2:5])):
            raise _Refused(f"a dtype state that numpy never writes for {self.name}")
        self.order, self._set = state[1], True

    def __repr__(self):
        return f"numpy.dtype({self.name!r})"

    def dtype(self):
        base = _DTYPES[self.name]
        return base if self.order in ("|", "=") or base.itemsize == 1 \
            else base.newbyteorder(self.order)


def _dtype_of(value, what):
    if not isinstance(value, _DtypeName):
        raise _Refused(f"{what} of dtype {value!r}")
    return value.dtype()


def _shape_of(shape):
    if (not isinstance(shape, tuple) or len(shape) > 32
            or not all(type(n) is int and 0 <= n for n in shape)):
        raise _Refused(f"an array of shape {shape!r}")
    size = 1
    for n in shape:
        size *= n
    return size


def _resolved(value, memo, depth=0):
    """A row's value once the whole pickle is read (when no later step can change a list
    any more, as np.load sees them): every stand-in replaced by the array it built, and
    every list by a list of resolved values. A list or an array the pickle references
    twice is resolved once (``memo``, by identity: 30 references to one list, eight levels
    deep, would otherwise be 30**8 copies from 779 bytes); refuses a stand-in not built
    (or one inside itself) and a dtype."""
    if isinstance(value, (_PendingArray, list)):
        hit = memo.get(id(value))
        if hit is not None and hit[0] is value:
            if hit[1] is _IN_PROGRESS:
                raise _Refused("an array or a list inside itself")
            return hit[1]
        if depth >= _MAX_DEPTH:
            raise _Refused(f"lists or arrays nested more than {_MAX_DEPTH} deep")
        memo[id(value)] = (value, _IN_PROGRESS)  # the object kept: its id is not reused
        if isinstance(value, list):
            out = [_resolved(v, memo, depth + 1) for v in value]
        else:
            if value.array is None:
                raise _Refused("an array without its data")
            out = value.array
            if out.dtype.hasobject:  # its items as read, resolved now
                flat = out.reshape(-1)
                for i in range(flat.size):
                    flat[i] = _resolved(flat[i], memo, depth + 1)
        memo[id(value)] = (value, out)
        return out
    if isinstance(value, _DtypeName):
        raise _Refused("a dtype where a row holds indices")
    if isinstance(value, tuple):
        raise _Refused("a tuple where a row holds indices")
    return value


_IN_PROGRESS = object()


class _PendingArray:
    """What numpy's ``_reconstruct`` builds in a ground-truth file: a stand-in that the
    pickle's state turns into an array spacp makes itself, from the items or the bytes
    the file holds (checked against the shape and the dtype first: nothing is allocated
    that the file does not hold, no memory is left uninitialised)."""

    __slots__ = ("array",)

    def __init__(self, array=None):
        self.array = array

    def __setstate__(self, state):  # (version, shape, dtype, Fortran order, data)
        if self.array is not None or not isinstance(state, tuple) or len(state) not in (4, 5):
            raise _Refused("an array state that numpy never writes")
        shape, dtype, fortran, data = state[-4:]
        size = _shape_of(shape)
        dtype = _dtype_of(dtype, "an array")
        if not isinstance(fortran, bool):
            raise _Refused("an array state that numpy never writes")
        order = "F" if fortran else "C"
        if dtype.hasobject:
            if not isinstance(data, list) or len(data) != size:
                raise _Refused(f"an object array of shape {shape} whose state holds "
                               f"{len(data) if isinstance(data, list) else type(data).__name__}"
                               " items")
            flat = np.empty(size, dtype=object)
            for i, item in enumerate(data):  # one by one: a list item stays one item
                flat[i] = item  # as read: resolved once the whole pickle is (_resolved)
            # numpy lists an object array's items in C order, whatever its memory order
            self.array = flat.reshape(shape)
            return
        if dtype.kind == "f" and size:
            raise _Refused(f"an array of dtype {dtype}")
        if not isinstance(data, (bytes, bytearray)) or len(data) != size * dtype.itemsize:
            raise _Refused(f"an array of shape {shape} and dtype {dtype} whose data is not "
                           f"its {size * dtype.itemsize} bytes")
        self.array = np.frombuffer(bytes(data), dtype=dtype).reshape(shape, order=order).copy()


class _NdarrayName:
    """What the global ``numpy.ndarray`` stands for in a ground-truth file: the type
    argument of numpy's ``_reconstruct``, and nothing else (calling it is refused, and it
    holds no state a pickle could set)."""

    __slots__ = ()

    def __call__(self, *args, **kwargs):
        raise _Refused("a call of numpy.ndarray outside numpy's _reconstruct")

    def __repr__(self):
        return "numpy.ndarray"

    def __reduce__(self):  # never pickled: a stand-in while one file is read
        raise TypeError("_NdarrayName is not picklable")


_NDARRAY = _NdarrayName()


def _reconstruct(subtype, shape, dtype_code):
    """numpy's ``_reconstruct(ndarray, (0,), b"b")``, as numpy writes it: a stand-in whose
    state (the next step of the pickle) gives the array."""
    if subtype is not _NDARRAY or shape != (0,) or dtype_code not in (b"b", "b"):
        raise _Refused(f"numpy's _reconstruct with {subtype!r}, {shape!r}, {dtype_code!r}")
    return _PendingArray()


def _scalar(dtype, data=None):
    """numpy's ``scalar(dtype, bytes)`` for an integer: a Python int."""
    dtype = _dtype_of(dtype, "a scalar")
    if dtype.kind not in "biu" or not isinstance(data, bytes) or len(data) != dtype.itemsize:
        raise _Refused(f"a scalar of dtype {dtype}")
    return np.frombuffer(data, dtype=dtype)[0].item()


def _frombuffer(buffer, dtype, shape, order):
    """numpy's ``_frombuffer`` (pickle protocol 5's arrays): the buffer's bytes, checked,
    as a built stand-in (the array itself never on the pickle's stack, where a later step
    could set its state or its items)."""
    dtype = _dtype_of(dtype, "an array")
    size = _shape_of(shape)
    if isinstance(buffer, pickle.PickleBuffer):
        buffer = buffer.raw().tobytes()
    if (dtype.hasobject or (dtype.kind == "f" and size) or order not in ("C", "F")
            or not isinstance(buffer, (bytes, bytearray))
            or len(buffer) != size * dtype.itemsize):
        raise _Refused(f"an array of shape {shape!r} and dtype {dtype} that numpy never writes")
    return _PendingArray(np.frombuffer(bytes(buffer), dtype=dtype).reshape(
        shape, order=order).copy())


def _bytes(*args):
    """``bytes()``: how pickle protocol 2 writes empty bytes."""
    if args:
        raise _Refused("a call of bytes with arguments")
    return b""


def _latin1(text, encoding):
    """``_codecs.encode(text, "latin1")``: how pickle protocol 2 writes bytes."""
    if not isinstance(text, str) or encoding not in ("latin1", "latin-1"):
        raise _Refused(f"_codecs.encode of {type(text).__name__} to {encoding!r}")
    return text.encode("latin1")


def _dtype(code, align=False, copy=False):
    return _DtypeName(code, align, copy)


def _per_load(function, *bound):
    """``function`` as a new function object for one file (a pickle can set attributes on
    a function it is handed: on spacp's own they would outlive the file)."""
    def call(*args):
        return function(*bound, *args)

    call.__name__ = call.__qualname__ = function.__name__
    return call


class _ArrayUnpickler(pickle.Unpickler):
    """Admits only the globals a pickled object array of integers and lists needs, each
    one spacp's own function (no numpy constructor is ever called with what a file says)."""

    def __init__(self, file, path):
        super().__init__(file)
        self._path = path
        # every global a new function object of this file's (no class, no module-level
        # function: a BUILD step sets attributes on what it is given)
        reconstruct, frombuffer = _per_load(_reconstruct), _per_load(_frombuffer)
        bytes_ = _per_load(_bytes)
        self._allowed = {("numpy", "ndarray"): _NDARRAY, ("numpy", "dtype"): _per_load(_dtype),
                         ("_codecs", "encode"): _per_load(_latin1),
                         ("__builtin__", "bytes"): bytes_, ("builtins", "bytes"): bytes_}
        scalar = _per_load(_scalar)
        for module in ("numpy.core.multiarray", "numpy._core.multiarray"):
            self._allowed[(module, "_reconstruct")] = reconstruct
            self._allowed[(module, "scalar")] = scalar
        for module in ("numpy.core.numeric", "numpy._core.numeric"):
            self._allowed[(module, "_frombuffer")] = frombuffer

    def find_class(self, module, name):
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise _Refused(
                f"{self._path} asks to load {module}.{name}, which a ground-truth file "
                "never holds; refused (nothing from the file was run)") from None

    def persistent_load(self, pid):
        raise _Refused(f"{self._path} holds a persistent reference; refused")


def _read_npy(path):
    """The array of a ``.npy`` file; object arrays through the restricted unpickler."""
    from numpy.lib import format as npy_format  # light: only when a .npy is read

    path = Path(path)
    if not path.is_file():
        state = "is not a file" if path.exists() else "does not exist"
        raise FileNotFoundError(f"ground-truth file {path} {state}")
    with open(path, "rb") as fp:
        try:
            version = npy_format.read_magic(fp)
            if version == (1, 0):
                shape, _fortran, dtype = npy_format.read_array_header_1_0(fp)
            else:
                shape, _fortran, dtype = npy_format.read_array_header_2_0(fp)
        except (ValueError, OSError, SyntaxError) as exc:
            raise ValueError(f"{path} is not a readable .npy file ({exc})") from None
        if not dtype.hasobject:
            needed = int(np.prod(shape, dtype=object)) * dtype.itemsize
            held = os.fstat(fp.fileno()).st_size - fp.tell()
            if needed != held:  # checked before numpy allocates what the header promises
                raise ValueError(f"{path} is not a readable .npy file (its header promises "
                                 f"{needed} bytes of data, the file holds {held})")
            fp.seek(0)
            try:
                return np.load(fp, allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise ValueError(f"{path} is not a readable .npy file ({exc})") from None
        data = fp.read()  # the pickle, in memory: its lengths are checked against it
        try:
            # a pass over the opcodes first: a length past the file's end (BINBYTES8 of
            # 32 TB in 141 bytes) is refused before the unpickler allocates it
            for _ in pickletools.genops(io.BytesIO(data)):
                pass
        except Exception as exc:
            raise ValueError(f"{path} holds a malformed object array ({type(exc).__name__}: "
                             f"{exc})") from None
        try:
            array = _ArrayUnpickler(io.BytesIO(data), path).load()
        except _Refused as exc:
            message = str(exc)
            if str(path) not in message:
                message = (f"{path} holds {message}, which a ground-truth file never holds; "
                           "refused")
            raise ValueError(message) from None
        except Exception as exc:  # a truncated or malformed pickle: never a traceback
            raise ValueError(f"{path} holds a malformed object array ({type(exc).__name__}: "
                             f"{exc})") from None
    if isinstance(array, _PendingArray):
        try:
            array = _resolved(array, {}, depth=-1)  # its items at depth 0
        except _Refused as exc:
            raise ValueError(f"{path} holds {exc}, which a ground-truth file never holds; "
                             "refused") from None
        except RecursionError:
            raise ValueError(f"{path} holds values nested too deep; refused") from None
    if not isinstance(array, np.ndarray) or array.dtype != np.dtype(dtype):
        what = f"an array of dtype {array.dtype}" if isinstance(array, np.ndarray) else \
            f"a {type(array).__name__}"
        raise ValueError(f"{path} holds {what}, not the object array its header says")
    if array.shape != tuple(shape):
        raise ValueError(f"{path}: its header says shape {tuple(shape)} but it holds "
                         f"{array.shape}")
    return array


_INT64_MIN, _INT64_MAX = int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max)


def _number(v):
    """An integer as a message shows it: past Python's 4,300 digits of ``str`` (where
    formatting it fails), by its size."""
    try:
        return str(v)
    except ValueError:
        return f"an integer of about {int(v.bit_length() * math.log10(2)):,} digits"


def _as_indices(value, where):
    """The database indices of one VPR-Bench row (a list, an array or one integer)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{where}: expected database indices, got {value!r}")
    if isinstance(value, (int, np.integer)):
        value = [value]
    if isinstance(value, np.ndarray) and value.dtype == object:
        value = list(value.ravel())
    if isinstance(value, (list, tuple)):
        if not all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
                   for v in value):
            raise ValueError(f"{where}: expected a list of integer database indices")
        value = [int(v) for v in value]
        for v in value:  # beyond int64 (numpy's OverflowError, or a silent wrap-around)
            if not _INT64_MIN <= v <= _INT64_MAX:
                raise ValueError(f"{where}: the database index {_number(v)} is not a "
                                 "possible index")
        return np.array(value, np.int64)
    if isinstance(value, np.ndarray) and (value.dtype.kind in "iu" or value.size == 0):
        if value.dtype.kind == "u" and value.size and value.max() > _INT64_MAX:
            raise ValueError(f"{where}: the database index {int(value.max())} is not a "
                             "possible index")
        return np.asarray(value, np.int64).ravel()
    raise ValueError(f"{where}: expected a list of integer database indices, got "
                     f"{type(value).__name__}")


def read_vpr_bench_ground_truth(path):
    """The positive database indices of every query from VPR-Bench's
    ``ground_truth_new.npy``, read without running code from the file.

    The file is an object array of shape ``(n_query, 2)``, each row ``[query index,
    positives]`` (a list or array of database indices, or one index). Only NumPy arrays,
    dtypes, scalars, lists and integers are admitted by the unpickler; a file that asks for
    anything else (``os.system``, a class with ``__reduce__``) is refused with a
    ``ValueError`` before any of it runs. A plain (not object) integer array of shape
    ``(n_query, 2)`` (one positive a query) is read too.

    Parameters
    ----------
    path : str or path

    Returns
    -------
    list of ndarray of int
        ``positives[i]``: the database indices that show query ``i``.

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp.datasets import read_vpr_bench_ground_truth
    >>> rows = np.empty((2, 2), dtype=object)
    >>> rows[0], rows[1] = [0, [0, 1]], [1, [2]]
    >>> path = tempfile.mkdtemp() + "/ground_truth_new.npy"
    >>> np.save(path, rows, allow_pickle=True)     # as VPR-Bench writes it
    >>> [p.tolist() for p in read_vpr_bench_ground_truth(path)]
    [[0, 1], [2]]
    """
    return _positives_of_rows(_read_npy(path), path)


def _positives_of_rows(array, path):
    """The positives per query of VPR-Bench's rows ``[query index, positives]``."""
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
        raise ValueError(f"{path} has shape {array.shape}; VPR-Bench's ground truth is "
                         "(n_query, 2): rows of [query index, positive database indices]")
    if array.dtype != object and array.dtype.kind not in "iu":
        raise ValueError(f"{path} holds {array.dtype}; expected query and database indices")
    n_q = len(array)
    positives = [None] * n_q
    seen = {}  # rows sharing one list (np.save writes it once): converted once
    for row in range(n_q):
        q = array[row, 0]
        if isinstance(q, (bool, np.bool_)) or not isinstance(q, (int, np.integer)):
            raise ValueError(f"{path}, row {row}: the query index is {q!r}, not an integer")
        q = int(q)
        if not 0 <= q < n_q:
            raise ValueError(f"{path}, row {row}: query index {_number(q)} outside "
                             f"0..{n_q - 1}")
        if positives[q] is not None:
            raise ValueError(f"{path}: query {q} has two rows")
        value = array[row, 1]
        hit = seen.get(id(value))
        if hit is None or hit[0] is not value:
            hit = seen[id(value)] = (value, _as_indices(value, f"{path}, row {row}"))
        positives[q] = hit[1]
    return positives


def _kept(seq):
    """The positions (in its folder) of the frames a loaded sequence kept."""
    return np.asarray(seq._indices, np.int64)


def _paths(seq):
    return [seq._loader.paths[i] for i in _kept(seq)]


def _restrict(gt, queries, database):
    """The ground truth of the frames the loaders kept (``on_error="skip"``)."""
    q, d = _kept(queries), _kept(database)
    if len(q) == gt.n_query and len(d) == gt.n_database:
        return gt
    return gt.take(queries=q, database=d)


def load_vpr_bench(folder, *, check="all", on_error="raise"):
    """A VPR-Bench dataset folder: ``ref/`` (the database), ``query/`` (the queries), both
    in file-name order, and ``ground_truth_new.npy``.

    Parameters
    ----------
    folder : str or path
    check, on_error :
        As in :func:`load_sequence`; a skipped image leaves the ground truth with it.

    Returns
    -------
    database, queries : ImageSequence
        Lazily loaded.
    ground_truth : GroundTruth
        ``(len(queries), len(database))``.

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_vpr_bench
    >>> root = tempfile.mkdtemp()
    >>> for part, n in (("ref", 3), ("query", 2)):
    ...     for i in range(n):
    ...         write_image(f"{root}/{part}/{i}.png", np.full((8, 8, 3), i, np.uint8))
    >>> rows = np.empty((2, 2), dtype=object)
    >>> rows[0], rows[1] = [0, [0]], [1, [1, 2]]
    >>> np.save(f"{root}/ground_truth_new.npy", rows, allow_pickle=True)
    >>> database, queries, gt = load_vpr_bench(root)
    >>> len(database), len(queries), gt.positives(1).tolist()
    (3, 2, [1, 2])
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"VPR-Bench folder {folder} does not exist or is not a folder")
    for part in ("ref", "query", "ground_truth_new.npy"):
        if not (folder / part).exists():
            raise FileNotFoundError(f"{folder} has no {part}: a VPR-Bench folder holds ref/ "
                                    "(the database), query/ and ground_truth_new.npy")
    database = load_sequence(folder / "ref", check=check, on_error=on_error)
    queries = load_sequence(folder / "query", check=check, on_error=on_error)
    positives = read_vpr_bench_ground_truth(folder / "ground_truth_new.npy")
    n_db, n_q = len(database._loader.paths), len(queries._loader.paths)
    if len(positives) != n_q:
        raise ValueError(f"{folder / 'ground_truth_new.npy'} has {len(positives)} queries but "
                         f"{folder / 'query'} holds {n_q} images")
    for i, p in enumerate(positives):
        if p.size and (p.min() < 0 or p.max() >= n_db):
            raise ValueError(f"{folder / 'ground_truth_new.npy'}: query {i} names database "
                             f"image {int(p.max() if p.max() >= n_db else p.min())} but "
                             f"{folder / 'ref'} holds {n_db} images")
    gt = GroundTruth.from_lists(positives, n_db)
    return database, queries, _restrict(gt, queries, database)


_MAX_GT_KEYS = 2**27  # 1 GiB of int64 pair keys: 134 million positives, far past any route
_GT_CHUNK = 2**22  # elements of a GThard member read at a time (at most 32 MiB)


def _check_npz_members(path, archive, shape):
    """Every ``.npy`` member's header against its uncompressed size (and, given ``shape``
    ``(n_query, n_database)``, GThard's and GTsoft's against the folders), before numpy
    allocates or decompresses what a header promises. Returns ``{name: (zip info, shape,
    fortran order, dtype, data offset)}`` of GThard and GTsoft."""
    from numpy.lib import format as npy_format  # light: only when a .npy is read

    found = {}
    for info in archive.infolist():
        if info.filename in ("GThard", "GTsoft"):  # numpy would read it whole, as bytes
            raise ValueError(f"{path}: its member {info.filename} is not a .npy array "
                             f"(a VPR_Tutorial GT.npz holds {info.filename}.npy)")
        if not info.filename.endswith(".npy"):
            continue
        try:
            with archive.open(info) as fp:
                version = npy_format.read_magic(fp)
                read = (npy_format.read_array_header_1_0 if version == (1, 0)
                        else npy_format.read_array_header_2_0)
                member_shape, fortran, dtype = read(fp)
                offset = fp.tell()
        except Exception as exc:  # a broken member
            raise ValueError(f"{path}: {info.filename} is not a readable .npy "
                             f"({type(exc).__name__}: {exc})") from None
        needed = int(np.prod(member_shape, dtype=object)) * dtype.itemsize
        if not dtype.hasobject and needed != info.file_size - offset:
            raise ValueError(f"{path}: {info.filename} is not a readable .npy (its header "
                             f"promises {needed} bytes of data, it holds "
                             f"{info.file_size - offset})")
        name = info.filename[:-4]
        if name not in ("GThard", "GTsoft"):
            continue
        if dtype.kind not in "biuf" or dtype.itemsize > 8:
            raise ValueError(f"{path}: its {name} is an array of {dtype}; expected "
                             "booleans (or the numbers 0 and 1)")
        if len(member_shape) != 2 or 0 in member_shape:
            raise ValueError(f"{path}: its {name} has shape {tuple(member_shape)}; expected a "
                             "non-empty 2-D (database, query) matrix")
        if shape is not None and tuple(member_shape) != (shape[1], shape[0]):
            raise ValueError(f"{path} is (database, query) = {tuple(member_shape)} "
                             f"(its {name}) but the folders hold {shape[1]} and "
                             f"{shape[0]} images")
        found[name] = (info, tuple(member_shape), fortran, dtype, offset)
    return found


def _member_keys(path, archive, name, member):
    """The sorted keys ``query * n_database + database`` of a (database, query) 0/1 member,
    read a block at a time: memory in the positives, never the whole matrix."""
    info, (n_db, n_q), fortran, dtype, offset = member
    kind = np.dtype(f"u{dtype.itemsize}") if dtype.kind == "b" else dtype  # raw 0/1 bytes
    keys, count, start = [], 0, 0
    with archive.open(info) as fp:
        fp.read(offset)
        while start < n_db * n_q:
            take = min(_GT_CHUNK, n_db * n_q - start)
            block = np.frombuffer(fp.read(take * dtype.itemsize), dtype=kind)
            if block.size != take:
                raise ValueError(f"{path}: {info.filename} is not a readable .npy (it ends "
                                 f"after {start + block.size} of {n_db * n_q} values)")
            if (block.size and (block.min() < 0 or block.max() > 1)) or (
                    kind.kind == "f" and not np.isin(block, (0, 1)).all()):
                raise ValueError(f"{path}: its {name} must hold booleans (0 or 1), got other "
                                 "values")
            flat = np.flatnonzero(block).astype(np.int64) + start
            count += flat.size
            if count > _MAX_GT_KEYS:
                raise ValueError(f"{path}: its {name} holds more than {_MAX_GT_KEYS:,} "
                                 "positive pairs, past the 1 GiB of pair keys spacp makes")
            # Fortran order runs down the database first: its flat index is the key
            keys.append(flat if fortran else (flat % n_q) * n_db + flat // n_q)
            start += take
    return np.sort(np.concatenate(keys)) if keys else np.zeros(0, np.int64)


def read_vpr_tutorial_ground_truth(path, shape=None):
    """``GThard`` (and ``GTsoft``) of a VPR_Tutorial ``GT.npz``, as a GroundTruth
    ``(n_query, n_database)``: VPR_Tutorial's matrices are ``(n_database, n_query)``.
    ``shape``: the ``(n_query, n_database)`` the folders hold, checked from the headers
    before anything is decompressed. The matrices are read a block at a time, so that
    memory grows with the positive pairs, not with the matrix."""
    path = Path(path)
    if not path.is_file():
        state = "is not a file" if path.exists() else "does not exist"
        raise FileNotFoundError(f"ground-truth file {path} {state}")
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:  # a .npz is a zip archive of .npy files
        raise ValueError(f"{path} is not a readable .npz file (not a zip archive of .npy "
                         f"files: {exc})") from None
    with archive:
        members = _check_npz_members(path, archive, shape)
        if "GThard" not in members:
            held = ", ".join(i.filename.removesuffix(".npy") for i in archive.infolist())
            raise ValueError(f"{path} has no GThard (it holds {held or 'nothing'}); a "
                             "VPR_Tutorial GT.npz holds GThard and GTsoft")
        hard = members["GThard"]
        soft = members.get("GTsoft")
        if soft is not None and soft[1] != hard[1]:
            raise ValueError(f"{path}: its GTsoft has shape {soft[1]} but its GThard "
                             f"{hard[1]}")
        try:
            hard_keys = _member_keys(path, archive, "GThard", hard)
            soft_keys = () if soft is None else _member_keys(path, archive, "GTsoft", soft)
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error, lzma.LZMAError) as exc:
            raise ValueError(f"{path} is not a readable .npz file ({exc})") from None
    n_db, n_q = hard[1]
    return GroundTruth(n_q, n_db, hard_keys, soft_keys)


def load_vpr_tutorial(folder, database, queries, *, ground_truth="GT.npz", check="all",
                      on_error="raise"):
    """A VPR_Tutorial-style dataset folder: two image folders and ``GT.npz`` with
    ``GThard`` and ``GTsoft`` of shape ``(n_database, n_query)`` (VPR_Tutorial's
    orientation; transposed here).

    Parameters
    ----------
    folder : str or path
    database, queries : str
        The image sub-folders (for StLucia ``"100909_0845"`` and ``"180809_1545"``; for
        SFU ``"dry"`` and ``"jan"``), or paths.
    ground_truth : str or path, default="GT.npz"
        Relative to ``folder``.
    check, on_error :
        As in :func:`load_sequence`.

    Returns
    -------
    database, queries : ImageSequence
    ground_truth : GroundTruth
        Hard positives, and the soft-only pairs ignored by the metrics.

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_vpr_tutorial
    >>> root = tempfile.mkdtemp()
    >>> for part in ("day", "night"):
    ...     for i in range(3):
    ...         write_image(f"{root}/{part}/{i}.jpg", np.full((8, 8, 3), 9 * i, np.uint8))
    >>> hard = np.eye(3, dtype=bool)
    >>> np.savez(f"{root}/GT.npz", GThard=hard, GTsoft=hard | np.eye(3, k=1, dtype=bool))
    >>> db, q, gt = load_vpr_tutorial(root, "day", "night")
    >>> gt.n_hard, gt.n_ignored
    (3, 2)
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"dataset folder {folder} does not exist or is not a folder")
    db = load_sequence(folder / database, check=check, on_error=on_error)
    q = load_sequence(folder / queries, check=check, on_error=on_error)
    want = (len(q._loader.paths), len(db._loader.paths))
    gt = read_vpr_tutorial_ground_truth(folder / ground_truth, shape=want)
    if gt.shape != want:
        raise ValueError(f"{folder / ground_truth} is (database, query) = "
                         f"{gt.shape[::-1]} but {folder / database} holds {want[1]} and "
                         f"{folder / queries} {want[0]} images")
    return db, q, _restrict(gt, q, db)


_LATLON = (("latitude", "longitude"), ("lat", "lon"), ("lat", "lng"))
_XYZ = (("x", "y", "z"), ("x", "y"), ("easting", "northing"), ("utm_east", "utm_north"))


def read_positions_csv(path):
    """``({resolved image path: position}, metric)`` of a CSV with a header: ``image`` and
    either ``x, y[, z]`` (metres) or ``latitude, longitude`` (degrees)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"positions file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (UnicodeDecodeError, OSError) as exc:
        raise ValueError(f"{path} is not a readable CSV file ({exc})") from None
    first = text.split("\n", 1)[0]
    delimiter = next((d for d in (",", ";", "\t") if d in first), ",")  # a spreadsheet's ;
    reader = csv.reader(io.StringIO(text), delimiter=delimiter)
    try:
        rows = list(reader)
    except csv.Error as exc:  # a field past the csv module's limit, a stray quote
        raise ValueError(f"{path} is not a readable CSV file ({exc}, reading line "
                         f"{reader.line_num}; an unclosed quote on a line before makes the "
                         "rest of the file one field)") from None
    if not rows:
        raise ValueError(f"{path} is empty; expected a header such as image,x,y or "
                         "image,latitude,longitude")
    header = [h.strip().lower() for h in rows[0]]
    if "image" not in header:
        raise ValueError(f"{path}: the header {rows[0]} has no 'image' column")
    found = [(names, metric) for names, metric in
             [(n, "haversine") for n in _LATLON] + [(n, "euclidean") for n in _XYZ]
             if all(n in header for n in names)]
    if not found:
        raise ValueError(f"{path}: the header {rows[0]} names no coordinates; expected x,y "
                         "(or x,y,z) in metres, or latitude,longitude in degrees")
    # x,y within x,y,z is one position; two others (metres and degrees, x,y and easting,
    # northing) are two, and which one is meant is not a guess
    found = [(n, m) for n, m in found if not any(set(n) < set(o) for o, _ in found)]
    if len(found) > 1:
        raise ValueError(f"{path}: the header {rows[0]} names {len(found)} sets of "
                         f"coordinates ({' and '.join(','.join(n) for n, _ in found)}); "
                         "keep the columns of one")
    names, metric = found[0]
    twice = [h for h in ("image", *names) if header.count(h) > 1]
    if twice:  # which of the two columns is the position? not a guess
        raise ValueError(f"{path}: the header {rows[0]} names {', '.join(twice)} twice")
    columns = [header.index(n) for n in names]
    image_col = header.index("image")
    positions = {}
    for line, row in enumerate(rows[1:], start=2):
        if not row or not any(cell.strip() for cell in row):
            continue
        extra = len(row) > len(header) and any(cell.strip() for cell in row[len(header):])
        if len(row) < len(header) or extra:  # (a trailing empty field is a spreadsheet's)
            raise ValueError(f"{path}, line {line}: {len(row)} fields, the header has "
                             f"{len(header)}")
        name = row[image_col].strip()
        try:
            if any("_" in row[c] for c in columns):  # Python's float reads 1_000 as 1000
                raise ValueError
            value = [float(row[c]) for c in columns]
        except ValueError:
            raise ValueError(f"{path}, line {line}: a coordinate of {name} is not a "
                             f"number: {[row[c] for c in columns]}") from None
        if not np.isfinite(value).all():
            raise ValueError(f"{path}, line {line}: a coordinate of {name} is not finite")
        image = Path(name)
        key = os.path.normcase(str((image if image.is_absolute() else path.parent / image)
                                   .resolve()))
        if key in positions:
            raise ValueError(f"{path}, line {line}: {name} has a second row")
        positions[key] = value
    return positions, metric


def load_with_positions(database, queries, positions, radius, *, soft_radius=None,
                        check="all", on_error="raise"):
    """Two image folders and a CSV of the position of every image: a database image
    within ``radius`` metres of a query's position shows its place (as Pittsburgh, Tokyo
    24/7 or MSLS evaluate, at 25 m).

    Parameters
    ----------
    database, queries : str or path
        Image folders (file-name order).
    positions : str or path
        A CSV file with a header: ``image`` (the image's path relative to the CSV's folder,
        such as ``database/0001.png``, or absolute) and either ``x, y`` (or ``x, y, z``)
        in metres or ``latitude, longitude`` in degrees (great-circle distance). Every
        image of both folders needs one row.
    radius : float
        Metres.
    soft_radius : float, optional
        Pairs within it but not within ``radius`` are ignored (neither right nor wrong).
    check, on_error :
        As in :func:`load_sequence`.

    Returns
    -------
    database, queries : ImageSequence
    ground_truth : GroundTruth

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from spacp._io import write_image
    >>> from spacp.datasets import load_with_positions
    >>> root = tempfile.mkdtemp()
    >>> lines = ["image,x,y"]
    >>> for part in ("database", "queries"):
    ...     for i in range(3):
    ...         write_image(f"{root}/{part}/{i}.png", np.full((8, 8, 3), i, np.uint8))
    ...         lines.append(f"{part}/{i}.png,{10 * i + (part == 'queries')},0")
    >>> _ = open(f"{root}/positions.csv", "w").write("\\n".join(lines))
    >>> db, q, gt = load_with_positions(f"{root}/database", f"{root}/queries",
    ...                                 f"{root}/positions.csv", radius=5)
    >>> [gt.positives(i).tolist() for i in range(3)]
    [[0], [1], [2]]
    """
    db = load_sequence(database, check=check, on_error=on_error)
    q = load_sequence(queries, check=check, on_error=on_error)
    return db, q, positions_ground_truth(db, q, positions, radius, soft_radius=soft_radius)


def positions_ground_truth(database, queries, positions, radius, *, soft_radius=None):
    """The GroundTruth of two loaded folders (``load_sequence``) from a CSV of positions,
    as :func:`load_with_positions`."""
    radius = check_radius(radius, "radius")
    soft_radius = check_radius(soft_radius, "soft_radius", allow_none=True)
    for seq, what in ((database, "database"), (queries, "queries")):
        if not isinstance(getattr(getattr(seq, "_loader", None), "paths", None), (list, tuple)):
            raise TypeError(f"{what} must be a folder loaded with spacp.datasets.load_sequence "
                            f"(its images' paths are what the CSV names), got "
                            f"{type(seq).__name__}; load_with_positions takes folders")
    table, metric = read_positions_csv(positions)
    used = set()

    def coordinates(seq, what):
        out, missing = [], []
        for p in seq._loader.paths:
            key = os.path.normcase(str(Path(p).resolve()))
            if key in table:  # read, not taken: one folder may be database and queries
                out.append(table[key])
                used.add(key)
            else:
                missing.append(p)
        if missing:
            raise ValueError(f"{positions} has no position for {len(missing)} {what} "
                             f"image(s), the first {missing[0]}")
        return np.array(out)

    dp, qp = coordinates(database, "database"), coordinates(queries, "query")
    unused = [key for key in table if key not in used]
    if unused:
        raise ValueError(f"{positions} has {len(unused)} row(s) of images in neither "
                         f"folder, the first {unused[0]}")
    try:
        gt = GroundTruth.from_positions(qp, dp, radius, soft_radius=soft_radius,
                                        metric=metric)
    except ValueError as exc:
        raise ValueError(f"{positions}: {exc}") from None
    return _restrict(gt, queries, database)
