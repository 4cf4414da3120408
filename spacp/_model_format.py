"""The model file's layout and the per-class state schemas (docs/model-format.md).

A model file is an uncompressed ZIP archive: ``manifest.json`` (the estimator tree as JSON:
class names from :data:`REGISTRY`, parameters, scalar fitted state, and a table of the
arrays), then one ``.npy`` member per array (little-endian, never of object dtype, data
aligned to 64 bytes in the file so that it can be memory-mapped), then the ZIP's central
directory and an end record whose comment is ``spacp-crc32:XXXXXXXX``, the CRC-32 of every
byte before the comment.

Nothing here imports an estimator module at import time: the registry names modules, and
the classes are imported by name when a file names them.
"""

import importlib
import json
import math
import numbers
import re
import struct
import zipfile
import zlib

import numpy as np

FORMAT = "spacp-model"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
ALIGN = 64
COMMENT_PREFIX = b"spacp-crc32:"
COMMENT_LEN = len(COMMENT_PREFIX) + 8
_EOCD = struct.Struct("<4s4H2LH")  # the ZIP end of central directory record (22 bytes)
_LOCAL = struct.Struct("<4s5H3L2H")  # a ZIP local file header (30 bytes)
_PAD_ID = 0xD935  # the extra-field id zip aligners use for padding
MAX_MANIFEST = 1 << 20  # bytes: a manifest is a few KB (the full-size model's: 8 KB)
MAX_NPY_HEADER = 4096

#: spacp's own classes, the only ones a model file may name: class name -> module.
#: Adding a class is this one line plus a ``_spacp_state`` schema on the class.
REGISTRY = {
    "AppearanceChangePredictor": "spacp.predictor",
    "SuperpixelSegmenter": "spacp.segmentation",
    "SuperpixelDescriptor": "spacp.descriptors",
    "HierarchicalVocabulary": "spacp.vocabulary",
    "TranslationDictionary": "spacp.dictionary",
    "SeqSLAM": "spacp.place_recognition.seqslam",
    "OnlineSeqSLAM": "spacp.place_recognition.online",
    "BriefGist": "spacp.place_recognition.brief_gist",
    "FabMap": "spacp.place_recognition.fabmap",
    "ChowLiuTree": "spacp.place_recognition.fabmap",
}

#: dtypes an array may have (stored little-endian; never object, void or string dtypes)
DTYPES = {"|b1": np.bool_, "|i1": np.int8, "<i2": np.int16, "<i4": np.int32, "<i8": np.int64,
          "|u1": np.uint8, "<u2": np.uint16, "<u4": np.uint32, "<u8": np.uint64,
          "<f2": np.float16, "<f4": np.float32, "<f8": np.float64}
# dotted identifiers, each optionally indexed (a member of a list of estimators: "[1]")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[[0-9]{1,4}\])?"
                   r"(\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]{1,4}\])?)*$")


class ModelFileError(ValueError):
    """A file that is not a valid spacp model file (corrupt, tampered, of an unknown kind).

    Every refusal of :func:`spacp.load` is one of these: the message names the file and
    what is wrong with it. Nothing in a model file is ever executed.

    Examples
    --------
    >>> import spacp
    >>> issubclass(spacp.ModelFileError, ValueError)
    True
    """


def registered_class(name):
    """The spacp class a file names, or None if ``name`` is not in the registry."""
    if not isinstance(name, str) or name not in REGISTRY:
        return None
    cls = getattr(importlib.import_module(REGISTRY[name]), name, None)
    return cls if isinstance(cls, type) and cls.__name__ == name else None


def params_before(cls, present):
    """The parameters of ``cls`` added after a file (or pickle) was written that lacks
    them, with the values that give its behaviour (``cls._spacp_params_before``): those of
    them not in ``present``."""
    return {k: v for k, v in getattr(cls, "_spacp_params_before", {}).items()
            if k not in present}


def registry_name(obj):
    """The registry name of ``obj``'s class if it is exactly a registered class, else None."""
    name = type(obj).__name__
    return name if registered_class(name) is type(obj) else None


# --------------------------------------------------------------------------- schemas
class Field:
    """One attribute of an estimator's fitted state (see :class:`Scalar`, :class:`Array`,
    :class:`ArrayList`, :class:`Sparse`, :class:`Nested`, :class:`NestedList`,
    :class:`Value`). ``before`` (a factory, or None): the value of files written before the
    field existed, which the loader fills in when a file lacks it; without one, a fitted
    estimator's file must hold the field."""

    def __init__(self, optional=False, before=None):
        self.optional = optional  # None is allowed
        self.before = before


class Scalar(Field):
    """An int, float, bool or str; ints and floats within [low, high] (symbols allowed)."""

    def __init__(self, kind, low=None, high=None, optional=False):
        super().__init__(optional)
        self.kind, self.low, self.high = kind, low, high


class Array(Field):
    """An ndarray of one dtype (a numpy name such as "float32"), a shape whose entries are
    ints or symbols (the name of an int field of the state or of the parameters, or a new
    name bound by its first use), and, for integer arrays used as indices, values within
    [low, high) (``high`` exclusive; ints or symbols)."""

    def __init__(self, dtype, shape, low=None, high=None, optional=False, before=None):
        super().__init__(optional, before)
        self.dtype = np.dtype(dtype).newbyteorder("<") if np.dtype(dtype).itemsize > 1 \
            else np.dtype(dtype)
        self.shape, self.low, self.high = tuple(shape), low, high


class ArrayList(Field):
    """A list of at most ``max_length`` ndarrays, each an :class:`Array` of ``dtype`` and
    ``shape`` whose new symbols are bound anew for every element (each may have its own
    dimensions; symbols naming the state or the parameters are checked for all).
    ``before``: as :class:`NestedList`'s."""

    def __init__(self, dtype, shape, max_length=None, before=None):
        super().__init__(False, before)
        self.element = Array(dtype, shape)
        self.max_length = max_length


class Sparse(Field):
    """A scipy CSR matrix: ``data`` of ``dtype``, ``indices`` and ``indptr`` of int32 or
    int64, of a shape of two symbols; checked to be a well-formed CSR matrix."""

    def __init__(self, dtype, shape, optional=False):
        super().__init__(optional)
        self.dtype, self.shape = np.dtype(dtype).newbyteorder("<"), tuple(shape)


class Nested(Field):
    """A fitted spacp estimator of one of ``classes`` (registry names; None: any)."""

    def __init__(self, classes=None, optional=False):
        super().__init__(optional)
        self.classes = classes


class NestedList(Field):
    """A list of fitted spacp estimators, each of one of ``classes`` (registry names), at
    most ``max_length`` of them. ``before`` (a factory, e.g. ``list``): the value of files
    written before the field existed, which the loader fills in when a file lacks it."""

    def __init__(self, classes=None, max_length=None, before=None):
        super().__init__(False, before)
        self.classes, self.max_length = classes, max_length


class Value(Field):
    """A small JSON value: None, bool, numbers, strings, and lists, tuples and str-keyed
    dicts of them (no arrays, no estimators)."""


class Derived:
    """State that is a function of the rest (``getattr(estimator, method)()``): not stored,
    computed on load after every check; saving checks that it still is that function."""

    def __init__(self, method):
        self.method = method


def narrowest(arr):
    """An integer array in the smallest integer dtype that holds its values (unsigned
    first), so that a file holds only the bytes its values need; others unchanged."""
    if arr.dtype.kind not in "iu" or arr.size == 0:
        return arr
    lo, hi = int(arr.min()), int(arr.max())
    for dtype in (np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32):
        info = np.iinfo(dtype)
        if info.min <= lo and hi <= info.max:
            return arr if np.dtype(dtype).itemsize >= arr.dtype.itemsize else arr.astype(dtype)
    return arr


class Transient:
    """State recomputed on demand (caches): not stored; ``factory()`` on load, or absent
    when ``factory`` is None."""

    def __init__(self, factory=None):
        self.factory = factory


# --------------------------------------------------------------------- value encoding
def encode_value(value, where, arrays=None, encode_estimator=None):
    """JSON for a parameter or a scalar state value. Tagged objects: {"tuple": [...]},
    {"dict": {...}}, {"estimator": {...}}; arrays only through the state schemas."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real) and not isinstance(value, np.ndarray):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{where} is {value}; a model file holds finite numbers only")
        return value
    if isinstance(value, (list, tuple)):
        items = [encode_value(v, f"{where}[{i}]", arrays, encode_estimator)
                 for i, v in enumerate(value)]
        return {"tuple": items} if isinstance(value, tuple) else items
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise ValueError(f"{where} is a dict with keys that are not strings")
        return {"dict": {k: encode_value(v, f"{where}[{k!r}]", arrays, encode_estimator)
                         for k, v in value.items()}}
    if encode_estimator is not None and hasattr(value, "get_params") \
            and not isinstance(value, type):
        return {"estimator": encode_estimator(value, where)}
    raise ValueError(f"{where} is a {type(value).__module__}.{type(value).__qualname__}, which "
                     "a model file cannot hold (it holds numbers, strings, lists, tuples, dicts "
                     "and spacp's own estimators)")


def decode_value(value, where, decode_estimator=None):
    """The inverse of :func:`encode_value`; anything else is a :class:`ModelFileError`."""
    if value is None or isinstance(value, (bool, str, int)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ModelFileError(f"{where} is {value}")
        return value
    if isinstance(value, list):
        return [decode_value(v, f"{where}[{i}]", decode_estimator) for i, v in enumerate(value)]
    if isinstance(value, dict) and len(value) == 1:
        (tag, inner), = value.items()
        if tag == "tuple" and isinstance(inner, list):
            return tuple(decode_value(v, f"{where}[{i}]", decode_estimator)
                         for i, v in enumerate(inner))
        if tag == "dict" and isinstance(inner, dict):
            return {k: decode_value(v, f"{where}[{k!r}]", decode_estimator)
                    for k, v in inner.items()}
        if tag == "estimator" and decode_estimator is not None:
            return decode_estimator(inner, where)
    raise ModelFileError(f"{where} holds {_short(value)}, which is not a value of the model "
                         "format (numbers, strings, lists, {\"tuple\": ...}, {\"dict\": ...}, "
                         "{\"estimator\": ...})")


def _short(value, n=80):
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= n else text[:n] + "..."


# ------------------------------------------------------------------------ the archive
def npy_header(dtype, shape):
    """The .npy (version 1.0) header of a C-ordered array: magic, version, header length,
    and the dict padded with spaces and a newline to a multiple of 64 bytes."""
    text = "{'descr': %r, 'fortran_order': False, 'shape': %r, }" % (dtype.str, tuple(shape))  # noqa: UP031 - numpy's own header format
    total = 10 + len(text) + 1
    text += " " * ((-total) % ALIGN) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text.encode("latin1")


def write_archive(fh, manifest, arrays):
    """Write the archive to an open binary file ``fh``: ``arrays`` maps a member name to a
    C-contiguous little-endian array; every array's data starts at a multiple of 64."""
    zf = zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True)
    try:
        _write_members(zf, fh, manifest, arrays)
    except BaseException:
        zf.fp = None  # abandoned (the caller removes the file): nothing more is written
        raise


def _write_members(zf, fh, manifest, arrays):
    data = json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False).encode("utf-8")
    if len(data) > MAX_MANIFEST:
        raise ValueError(f"the model's manifest would take {len(data):,} bytes, more than the "
                         f"{MAX_MANIFEST:,} a model file allows (a large training summary?)")
    info = zipfile.ZipInfo(MANIFEST, date_time=(1980, 1, 1, 0, 0, 0))
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)
    for member, arr in arrays.items():
        header = npy_header(arr.dtype, arr.shape)
        size = len(header) + arr.nbytes
        zip64 = size * 1.05 > zipfile.ZIP64_LIMIT
        info = zipfile.ZipInfo(member, date_time=(1980, 1, 1, 0, 0, 0))
        info.external_attr = 0o644 << 16
        info.file_size = size
        base = fh.tell() + _LOCAL.size + len(member.encode()) + (20 if zip64 else 0) + 4
        pad = (-(base + len(header))) % ALIGN
        info.extra = struct.pack("<HH", _PAD_ID, pad) + b"\0" * pad
        with zf.open(info, "w", force_zip64=zip64) as dest:
            dest.write(header)
            if arr.nbytes:
                dest.write(memoryview(np.ascontiguousarray(arr)).cast("B"))
    zf.comment = COMMENT_PREFIX + b"00000000"
    zf.close()


def seal(fh):
    """Write the CRC-32 of every byte before the comment into the comment (``fh`` open
    for reading and writing, positioned anywhere)."""
    fh.seek(0, 2)
    end = fh.tell() - 8
    fh.seek(0)
    crc, left = 0, end
    while left:
        block = fh.read(min(left, 1 << 22))
        crc = zlib.crc32(block, crc)
        left -= len(block)
    fh.seek(end)
    fh.write(b"%08x" % crc)


def check_seal(buf, where):
    """The file's own CRC-32 against its comment (before anything else is parsed)."""
    n = len(buf)
    if n < _EOCD.size + COMMENT_LEN:
        raise ModelFileError(f"{where} is truncated ({n} bytes)")
    eocd = n - COMMENT_LEN - _EOCD.size
    sig, *_, comment_len = _EOCD.unpack_from(buf, eocd)
    comment = bytes(buf[n - COMMENT_LEN:])
    if sig != b"PK\x05\x06" or comment_len != COMMENT_LEN or \
            not comment.startswith(COMMENT_PREFIX):
        if b"PK\x05\x06" in bytes(buf[max(0, n - (1 << 16) - _EOCD.size):]) and \
                COMMENT_PREFIX not in bytes(buf[max(0, n - (1 << 16)):]):
            raise ModelFileError(f"{where} is a ZIP archive but not a spacp model file (it "
                                 "has no spacp checksum record)")
        raise ModelFileError(f"{where} is truncated or damaged: it does not end with spacp's "
                             "checksum record")
    want = comment[len(COMMENT_PREFIX):]
    with memoryview(buf) as whole, whole[:n - 8] as covered:  # no copy of the file
        crc = zlib.crc32(covered) & 0xFFFFFFFF
    if crc != _hex(want, where):
        raise ModelFileError(f"{where} is damaged: its checksum does not match its contents "
                             "(the file was changed or truncated after spacp wrote it)")


def _hex(text, where):
    try:
        return int(text.decode("ascii"), 16)
    except (UnicodeDecodeError, ValueError):
        raise ModelFileError(f"{where} is damaged: its checksum record is not hexadecimal") \
            from None


class Archive:
    """The members of an opened model file: ``buf`` the whole file (an mmap or bytes)."""

    def __init__(self, buf, where):
        import io  # stdlib, only for an in-memory archive

        self.buf, self.where = buf, where
        try:
            zf = zipfile.ZipFile(io.BytesIO(buf) if isinstance(buf, bytes) else _Reader(buf))
            infos = zf.infolist()
        except ModelFileError:
            raise
        except Exception as exc:  # zipfile raises many kinds on damaged archives
            raise ModelFileError(f"{where} is not a readable ZIP archive ({exc})") from None
        self.members = {}
        n = len(buf)
        for info in infos:
            if info.filename in self.members:
                raise ModelFileError(f"{where} holds member {info.filename!r} twice")
            if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
                raise ModelFileError(f"{where}: member {info.filename!r} is compressed or "
                                     "encrypted; spacp writes them stored")
            if not 0 <= info.header_offset <= n - _LOCAL.size:  # zipfile's offsets can be
                # negative for a shortened archive: unpack_from would read from the end
                raise ModelFileError(f"{where}: member {info.filename!r} lies beyond the ends "
                                     "of the file")
            sig, _, _, method, _, _, _, _, _, name_len, extra_len = _LOCAL.unpack_from(
                buf, info.header_offset)
            start = info.header_offset + _LOCAL.size + name_len + extra_len
            if sig != b"PK\x03\x04" or method != 0 or \
                    bytes(buf[info.header_offset + _LOCAL.size:
                              info.header_offset + _LOCAL.size + name_len]) != \
                    info.filename.encode("utf-8" if info.flag_bits & 0x800 else "cp437"):
                raise ModelFileError(f"{where}: the local header of member {info.filename!r} "
                                     "does not match the archive's directory")
            if info.compress_size != info.file_size or start + info.file_size > n:
                raise ModelFileError(f"{where}: member {info.filename!r} declares "
                                     f"{info.file_size} bytes, beyond the file's {n}")
            self.members[info.filename] = (start, info.file_size, info.CRC)

    def read(self, member, limit):
        """A small member's bytes, its CRC checked."""
        if member not in self.members:
            raise ModelFileError(f"{self.where} has no member {member!r}")
        start, size, crc = self.members[member]
        if size > limit:
            raise ModelFileError(f"{self.where}: member {member!r} is {size} bytes, more "
                                 f"than the {limit} a {member} can be")
        data = bytes(self.buf[start:start + size])
        if zlib.crc32(data) & 0xFFFFFFFF != crc:
            raise ModelFileError(f"{self.where}: member {member!r} is damaged (CRC mismatch)")
        return data

    def array(self, member, dtype, shape, copy=True):
        """The array of a ``.npy`` member: its header must declare exactly ``dtype`` and
        ``shape`` (from the manifest, checked against the schema), and the member must hold
        exactly that many bytes, before anything is allocated."""
        start, size, hlen = self.header(member, dtype, shape)
        count = math.prod(shape)
        if size - 10 - hlen != count * dtype.itemsize:
            raise ModelFileError(f"{self.where}: member {member!r} holds {size - 10 - hlen} "
                                 f"bytes of data; {dtype.str} {tuple(shape)} needs "
                                 f"{count * dtype.itemsize}")
        view = np.frombuffer(self.buf, dtype=dtype, count=count,
                             offset=start + 10 + hlen).reshape(shape)
        if not dtype.isnative:
            return view.astype(dtype.newbyteorder("="))
        return view.copy() if copy else view

    def header(self, member, dtype, shape):
        """(start, size, header length) of a ``.npy`` member whose header declares exactly
        ``dtype`` and ``shape``."""
        if member not in self.members:
            raise ModelFileError(f"{self.where} has no member {member!r}")
        start, size, _ = self.members[member]
        head = bytes(self.buf[start:start + min(size, MAX_NPY_HEADER)])
        if len(head) < 10 or head[:8] != b"\x93NUMPY\x01\x00":
            raise ModelFileError(f"{self.where}: member {member!r} is not a .npy array "
                                 "(version 1.0)")
        (hlen,) = struct.unpack_from("<H", head, 8)
        if 10 + hlen > len(head):
            raise ModelFileError(f"{self.where}: member {member!r} has a .npy header longer "
                                 "than the member")
        if head[:10 + hlen] != npy_header(dtype, shape):
            text = head[10:10 + hlen].decode("latin1", "replace").strip()
            raise ModelFileError(f"{self.where}: member {member!r} has the header {text}; "
                                 f"the manifest declares dtype {dtype.str} and shape "
                                 f"{tuple(shape)} (object and other dtypes are refused)")
        return start, size, hlen


class _Reader:
    """A file-like view of an mmap for zipfile (reads copy only what is asked)."""

    def __init__(self, buf):
        self.buf, self.pos = buf, 0

    def seek(self, offset, whence=0):
        self.pos = offset if whence == 0 else (self.pos + offset if whence == 1
                                               else len(self.buf) + offset)
        self.pos = max(self.pos, 0)
        return self.pos

    def tell(self):
        return self.pos

    def read(self, n=-1):
        end = len(self.buf) if n is None or n < 0 else min(len(self.buf), self.pos + n)
        data = bytes(self.buf[self.pos:end])
        self.pos = max(self.pos, end)
        return data

    def seekable(self):
        return True


def check_name(name, where):
    if not isinstance(name, str) or not _NAME.match(name) or len(name) > 200:
        raise ModelFileError(f"{where}: {_short(name)} is not a valid array name")
    return name
