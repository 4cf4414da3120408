"""Saving and loading fitted models in spacp's model format: data only, never code.

A model file holds parameters as JSON and arrays as raw typed ``.npy`` members of an
uncompressed ZIP archive (docs/model-format.md gives the layout byte by byte). Loading
one never runs code from it: every class name is looked up in a fixed list of spacp's own
classes, every array's dtype and shape is checked against what its class expects before
anything is allocated, and index arrays are checked to lie in range before a compiled
kernel sees them. Model files written before this format (joblib pickles) are refused
unless their source is trusted explicitly (``trust_pickle=True``).
"""

import json
import math
import mmap
import os
from pathlib import Path

import numpy as np
from sklearn.utils._param_validation import InvalidParameterError, validate_parameter_constraints

from . import _model_format as fmt
from ._io import atomic_path
from ._model_format import REGISTRY, Array, Derived, ModelFileError, Nested, NestedList, Scalar, Sparse, Transient
from ._validation import fitted_constraints, validate_fitted_params
from ._version import __version__

__all__ = ["save", "load", "read_manifest", "convert", "ModelFileError",
           "IncompatibleModelError"]

_FORMAT = fmt.FORMAT
#: arrays of at least this many bytes stay memory-mapped with ``mmap_mode="r"``
_MMAP_MIN_BYTES = 1 << 20
# the first bytes of a joblib pickle: a pickle (protocol 2+), or joblib's compressors
_PICKLE_MAGIC = (b"\x80", b"\x78", b"\x1f\x8b", b"BZh", b"\xfd7zXZ", b"\x5d\x00\x00",
                 b"\x04\x22\x4d\x18")


class IncompatibleModelError(ModelFileError):
    """A model file that this version of spacp cannot read: a later format version, or a
    model written before spacp's safe format (a pickle) without explicit trust.

    Examples
    --------
    >>> from spacp.persistence import IncompatibleModelError, ModelFileError
    >>> issubclass(IncompatibleModelError, ModelFileError), issubclass(IncompatibleModelError, ValueError)
    (True, True)
    """


def _major_minor(version):
    parts = str(version).split(".")
    return tuple(parts[:2])


# ============================================================================== saving
def _schema(cls):
    schema = getattr(cls, "_spacp_state", None)
    if not isinstance(schema, dict):
        raise TypeError(f"{cls.__name__} is registered but declares no _spacp_state schema")
    return schema


def _refuse_class(obj, where):
    cls = type(obj)
    return ValueError(
        f"{where} is a {cls.__module__}.{cls.__qualname__}, which is not one of spacp's own "
        f"classes: a spacp model file holds only spacp's estimators ({', '.join(REGISTRY)}), "
        "so that loading one never runs code. To keep a model with your own stage, save it "
        "with joblib.dump(model, path) (a pickle: loading it runs code from the file, so "
        "load such files only from sources you trust)")


def _check_params(est, params, where, name):
    """Refuse to write parameters that ``load`` would refuse (its ``_validate_params``):
    one set after ``fit`` (``set_params(dither="no")``) would otherwise make a file that
    cannot be read back. Estimator-valued parameters are checked as nodes of their own."""
    constraints = fitted_constraints(est)
    if not constraints:
        return
    try:
        validate_parameter_constraints(constraints, params, type(est).__name__)
    except InvalidParameterError as exc:
        raise ValueError(f"{where} ({name}): {exc} Nothing was written.") from None


class _Writer:
    def __init__(self):
        self.arrays = {}  # member name -> array
        self.table = {}  # array name -> {"member", "dtype", "shape"}

    def add_array(self, arr, where, dtype, narrow=False):
        arr = np.asarray(arr)
        if arr.dtype != dtype:
            raise ValueError(f"{where} is an array of {arr.dtype}; spacp's model format "
                             f"stores it as {dtype} (was it set by hand?)")
        if narrow:
            arr = fmt.narrowest(arr)
        arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")
                                   if arr.dtype.itemsize > 1 else arr.dtype)
        member = where + ".npy"
        self.arrays[member] = arr
        self.table[where] = {"member": member, "dtype": arr.dtype.str, "shape": list(arr.shape)}
        return {"array": where}

    def estimator(self, est, where):
        name = fmt.registry_name(est)
        if name is None:
            raise _refuse_class(est, where)
        schema = _schema(type(est))
        params = est.get_params(deep=False)
        if "memory" in params:  # a file never names a folder to write a cache into
            params["memory"] = None
        _check_params(est, params, where, name)
        if hasattr(est, "_spacp_check_save"):  # fitted state that load would refuse
            try:
                est._spacp_check_save()
            except ValueError as exc:
                raise ValueError(f"{where} ({name}): {exc} Nothing was written.") from None
        params = {k: fmt.encode_value(v, f"{where}.{k}", encode_estimator=self.estimator)
                  for k, v in params.items()}
        state = {}
        # attributes in name order: a model's bytes do not depend on the order its attributes
        # were set in (a loaded model sets them in another order than fit did)
        for key, value in sorted(vars(est).items()):
            if key in params or isinstance(schema.get(key), Transient):
                continue
            if isinstance(schema.get(key), Derived):
                if not _same(value, getattr(est, schema[key].method)()):
                    raise ValueError(f"{where}.{key} is not what {name} derives from the rest "
                                     "of its state (was it set by hand?)")
                continue
            if key not in schema:
                raise ValueError(f"{where} ({name}) has the attribute {key!r}, which spacp's "
                                 "model format does not describe; it cannot be saved safely")
            state[key] = self.field(schema[key], value, f"{where}.{key}")
        return {"class": name, "params": params, "state": state}

    def field(self, field, value, where):
        if value is None:
            if field.optional:
                return None
            raise ValueError(f"{where} is None")
        if isinstance(field, Array):
            if not isinstance(value, np.ndarray):
                raise ValueError(f"{where} is a {type(value).__name__}, not an ndarray")
            return self.add_array(value, where, field.dtype, narrow=True)
        if isinstance(field, Sparse):
            from scipy import sparse  # light: only for sparse state

            if not sparse.issparse(value) or value.format != "csr":
                raise ValueError(f"{where} is a {type(value).__name__}, not a CSR matrix")
            index_dtype = value.indices.dtype
            return {"csr": {
                "data": self.add_array(value.data, where + ".data", field.dtype,
                                       narrow=True)["array"],
                "indices": self.add_array(value.indices, where + ".indices",
                                          index_dtype)["array"],
                "indptr": self.add_array(value.indptr, where + ".indptr",
                                         value.indptr.dtype)["array"],
                "shape": [int(s) for s in value.shape]}}
        if isinstance(field, Nested):
            return {"estimator": self.estimator(value, where)}
        if isinstance(field, NestedList):
            if not isinstance(value, list):
                raise ValueError(f"{where} is a {type(value).__name__}, not a list")
            return {"estimators": [self.estimator(v, f"{where}[{i}]")
                                   for i, v in enumerate(value)]}
        if isinstance(field, fmt.ArrayList):
            if not isinstance(value, list):
                raise ValueError(f"{where} is a {type(value).__name__}, not a list")
            return {"arrays": [self.field(field.element, v, f"{where}[{i}]")
                               for i, v in enumerate(value)]}
        return fmt.encode_value(value, where)


def _same(a, b):
    return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype \
        and np.array_equal(a, b)


def save(model, path, *, training=None):
    """Save a fitted (or unfitted) spacp estimator to ``path`` in spacp's model format.

    The file holds data only (docs/model-format.md): the parameters and the scalar fitted
    state as JSON, every array as a raw little-endian ``.npy`` member of an uncompressed
    ZIP archive, a format version and the spacp version that wrote it. It is written
    atomically (a reader never sees a half-written file) and byte for byte the same for the
    same model; a save killed before it ends leaves the file at ``path`` as it was, and may
    leave its temporary file beside it (``.spacp-tmp-XXXXXXXX-NAME.tmp``, safe to delete).
    The written file is read back as :func:`load` reads it before it replaces ``path``, so
    a model that ``load`` would refuse (a parameter set after ``fit`` that its fitted state
    contradicts) is refused here, a ValueError, and the file at ``path`` stays as it was.
    Only spacp's own estimators can be saved: a pipeline with a stage of your own is refused
    (save it with joblib, at your own risk).

    Parameters
    ----------
    model : spacp estimator
        An :class:`~spacp.AppearanceChangePredictor`, one of its stages, or a place
        matcher of :mod:`spacp.place_recognition` (with its database).
    path : str or path
    training : dict or None, default=None
        A small JSON summary of the training data to record (``spacp info`` prints it);
        ``spacp fit`` records its folders, pairs and image size.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        If the model (or a part of it) is not one of spacp's classes, or holds a value the
        format cannot hold; the file at ``path`` is then left as it was.

    Examples
    --------
    >>> import tempfile, os
    >>> import spacp
    >>> path = os.path.join(tempfile.mkdtemp(), "model.spacp")
    >>> _ = spacp.save(spacp.SuperpixelSegmenter(n_segments=50), path)
    >>> spacp.load(path).n_segments
    50
    """
    path = Path(path)
    if not hasattr(model, "get_params") or isinstance(model, type):
        raise _refuse_class(model, "the model")
    if training is not None and not isinstance(training, dict):
        raise ValueError(f"training must be a dict (a small JSON summary) or None, got a "
                         f"{type(training).__name__}. Nothing was written.")
    writer = _Writer()
    node = writer.estimator(model, "model")
    manifest = {"format": _FORMAT, "format_version": fmt.FORMAT_VERSION,
                "spacp_version": __version__, "byte_order": "little",
                "training": None if training is None else fmt.encode_value(training, "training"),
                "model": node, "arrays": writer.table}
    try:
        with atomic_path(path) as tmp, open(tmp, "w+b") as fh:
            fmt.write_archive(fh, manifest, writer.arrays)
            fmt.seal(fh)
            fh.flush()
            os.fsync(fh.fileno())  # on disk before the rename makes it the model file
            _read_back(tmp)
    except OSError as exc:  # a full disk, a read-only folder: name the model file, not a
        # temporary one (the file at ``path`` is left as it was)
        raise OSError(exc.errno, f"cannot write the model file ({exc.strerror or exc})",
                      str(path)) from None
    return path


# ============================================================================= loading
def _read_back(tmp):
    """The file just written, loaded as :func:`load` loads it (memory-mapped, its warnings
    silenced): what load would refuse (a parameter set after ``fit`` that the fitted state
    contradicts, arrays that no longer fit the parameters) is refused before the file
    becomes the model file, which stays as it was."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load(tmp, mmap_mode="r")
    except ModelFileError as exc:
        what = str(exc).replace(f"{tmp}: ", "", 1).rstrip(".")
        raise ValueError(f"the model would not load back: {what}. Nothing was written.") \
            from None


def _check_path(path):
    path = Path(path)
    if path.is_dir():
        raise ModelFileError(f"{path} is a folder, not a model file")
    if not path.exists():
        if path.is_symlink():  # a broken link, or a loop of links
            try:
                target = os.readlink(path)
            except OSError:
                target = "?"
            raise FileNotFoundError(f"model file {path} is a link to {target}, which does not "
                                    "lead to a file (broken, or a loop of links)")
        raise FileNotFoundError(f"model file {path} does not exist")
    if not path.is_file():
        raise ModelFileError(f"{path} is not a regular file, not a model file")
    if path.stat().st_size == 0:  # /proc's files say 0 and hold text: not "empty" there
        raise ModelFileError(f"{path} is an empty file (or one whose size the system does "
                             "not report), not a spacp model file")
    return path


def _legacy_error(path):
    return IncompatibleModelError(
        f"{path} is an old spacp model file (a pickle, written before spacp's safe model "
        "format). Loading a pickle runs code from the file: only if you trust where it came "
        "from, load it with spacp.load(path, trust_pickle=True), or convert it once with "
        f"`spacp convert {path} NEW.spacp --trust-pickle`")


def _load_pickle(path):
    import joblib  # only for trusted legacy pickles

    try:
        payload = joblib.load(path)
    except Exception as exc:
        reason = str(exc) or type(exc).__name__
        raise ModelFileError(f"{path} is not a readable spacp model file: {reason}") from None
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise ModelFileError(f"{path} is not a spacp model file (use joblib.load for plain "
                             "pickles)")
    version = payload.get("spacp_version")
    if not isinstance(version, str):
        raise ModelFileError(f"{path} is a pickle that does not say which spacp wrote it "
                             "(no spacp_version): not a model file spacp wrote")
    if _major_minor(version) != _major_minor(__version__):
        raise IncompatibleModelError(
            f"{path} is a pickle written by spacp {version}; this is spacp {__version__}, "
            f"which reads pickles of version {'.'.join(_major_minor(__version__))}.x only: "
            f"convert it with spacp {version} (`spacp convert`), or refit the model")
    model = payload.get("model")
    if not hasattr(model, "get_params") or isinstance(model, type):
        raise ModelFileError(f"{path} is a pickle whose model is "
                             f"{'missing' if model is None else 'a ' + type(model).__name__}, "
                             "not a spacp estimator")
    return model


def _open(path):
    """(mmap of the file, its Archive, its manifest), the file's checksum and the
    manifest's format checked."""
    path = _check_path(path)
    with open(path, "rb") as fh:
        head = fh.read(8)
        if head[:4] != b"PK\x03\x04":
            raise _legacy_error(path) if head.startswith(_PICKLE_MAGIC) else ModelFileError(
                f"{path} is not a spacp model file (it is neither a spacp model archive nor "
                "an old pickle model)")
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        fmt.check_seal(buf, path)
        archive = fmt.Archive(buf, path)
        manifest = _parse_manifest(archive.read(fmt.MANIFEST, fmt.MAX_MANIFEST), path)
        if set(archive.members) != {fmt.MANIFEST} | {
                e["member"] for e in manifest["arrays"].values()}:
            raise ModelFileError(f"{path}: its members and the manifest's array table differ")
        for name, entry in manifest["arrays"].items():
            _check_entry_size(path, archive, name, entry)
    except BaseException:
        buf.close()
        raise
    return buf, archive, manifest


def _check_entry_size(path, archive, name, entry):
    """An array's declared shape fits what numpy can hold and is exactly its member's size
    (so that nothing is allocated, and ``spacp info`` reports nothing, beyond the file)."""
    dtype, shape = np.dtype(entry["dtype"]), entry["shape"]
    extent = dtype.itemsize
    for s in shape:  # stops at the first overflow: a long list of huge ints costs nothing
        extent *= max(s, 1) if s < 1 << 62 else 1 << 62
        if extent >= 1 << 62:
            break
    if extent >= 1 << 62:
        raise ModelFileError(f"{path}: array {name!r} declares the shape {fmt._short(shape)}, "
                             "beyond what any array can have")
    _, size, _ = archive.header(entry["member"], dtype, shape)
    want = len(fmt.npy_header(dtype, shape)) + math.prod(shape) * dtype.itemsize
    if size != want:
        raise ModelFileError(f"{path}: array {name!r} declares {dtype.str} "
                             f"{fmt._short(shape)}, {want:,} bytes with its header; its member "
                             f"holds {size:,}")


#: how deeply a manifest's JSON may nest (spacp's own nest about 10 levels); deeper is refused
#: before any recursive step (decoding, ``spacp info``'s printing) could exhaust the stack
MAX_DEPTH = 64


def _depth(value):
    """How deeply a parsed JSON value nests (without recursion; stops past MAX_DEPTH)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            deepest = max(deepest, depth)
            if deepest > MAX_DEPTH:
                return deepest
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict)
                                                  else value))
    return deepest


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def _parse_manifest(data, path):
    try:
        manifest = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ModelFileError(f"{path}: manifest.json is not valid JSON ({exc})") from None
    depth = _depth(manifest)
    if depth > MAX_DEPTH:
        raise ModelFileError(f"{path}: manifest.json nests more than {MAX_DEPTH} levels deep "
                             "(spacp's own nest about 10)")
    if not isinstance(manifest, dict) or manifest.get("format") != _FORMAT:
        raise ModelFileError(f"{path} is a ZIP archive but not a spacp model file (its "
                             "manifest.json does not say format \"spacp-model\")")
    version = manifest.get("format_version")
    writer = manifest.get("spacp_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ModelFileError(f"{path}: format_version {fmt._short(version)} is not a format "
                             "version")
    if version > fmt.FORMAT_VERSION:
        raise IncompatibleModelError(
            f"{path} is in spacp model format version {version} (written by spacp "
            f"{fmt._short(str(writer))[1:-1]}); this spacp ({__version__}) reads format version "
            f"{fmt.FORMAT_VERSION}: upgrade spacp to load it")
    if manifest.get("byte_order") != "little":
        raise ModelFileError(f"{path}: byte_order {fmt._short(manifest.get('byte_order'))} "
                             "(spacp writes \"little\")")
    arrays = manifest.get("arrays")
    if not isinstance(arrays, dict):
        raise ModelFileError(f"{path}: the manifest has no array table")
    for name, entry in arrays.items():
        fmt.check_name(name, path)
        if not (isinstance(entry, dict) and entry.get("member") == name + ".npy"
                and entry.get("dtype") in fmt.DTYPES and isinstance(entry.get("shape"), list)
                and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                        for s in entry["shape"])):
            raise ModelFileError(f"{path}: array {name!r} has the entry {fmt._short(entry)}; "
                                 "expected a member NAME.npy, a dtype of "
                                 f"{sorted(fmt.DTYPES)} and a shape of non-negative ints")
    if not isinstance(manifest.get("model"), dict):
        raise ModelFileError(f"{path}: the manifest has no model")
    training = fmt.decode_value(manifest.get("training"), f"{path}: training")
    if training is not None and not isinstance(training, dict):
        raise ModelFileError(f"{path}: the training summary is not a dict")
    manifest["training"] = training
    return manifest


class _Reader:
    """Decodes the estimator tree of a manifest, checking it against the schemas."""

    def __init__(self, path, archive, manifest, mmap_mode):
        self.path, self.archive, self.mmap_mode = path, archive, mmap_mode
        self.table = manifest["arrays"]
        self.used = set()

    def error(self, where, what):
        return ModelFileError(f"{self.path}: {where} {what}")

    def estimator(self, node, where):
        if not isinstance(node, dict) or set(node) != {"class", "params", "state"} or \
                not isinstance(node["params"], dict) or not isinstance(node["state"], dict):
            raise self.error(where, f"is {fmt._short(node)}; expected an estimator "
                             "{\"class\", \"params\", \"state\"}")
        name = node["class"]
        cls = fmt.registered_class(name)
        if cls is None:
            raise self.error(where, f"names the class {fmt._short(name)}, which is not one of "
                             f"spacp's classes ({', '.join(REGISTRY)}); a model file can "
                             "name only these")
        allowed = set(cls._get_param_names())
        unknown = sorted(set(node["params"]) - allowed)
        if unknown:
            raise self.error(where, f"({name}) has unknown parameters {unknown}")
        if node["params"].get("memory") is not None:  # spacp saves memory=None, always
            raise self.error(where, f"({name}) names the cache folder memory="
                             f"{fmt._short(node['params']['memory'], 300)}; a model file never "
                             "names a folder to write into (spacp saves memory=None)")
        params = {k: fmt.decode_value(v, f"{self.path}: {where}.{k}", self.nested_param)
                  for k, v in node["params"].items()}
        # a parameter added after a file was written: the value that gives that file's
        # behaviour, not today's default (a file predicts as it did when it was written)
        params.update(fmt.params_before(cls, params))
        try:
            est = cls(**params)
        except Exception as exc:  # an __init__ only stores; anything else is the file's
            raise self.error(where, f"({name}) cannot be constructed: {exc}") from None
        self.fill(est, name, node["state"], params, where)
        return est

    def nested_param(self, node, where):
        return self.estimator(node, where.split(": ", 1)[-1])

    def fill(self, est, name, state, params, where):
        schema = _schema(type(est))
        stored = {k: f for k, f in schema.items() if not isinstance(f, (Transient, Derived))}
        unknown = sorted(set(state) - set(stored))
        if unknown:
            raise self.error(where, f"({name}) has state {unknown} that {name} does not have")
        if state:
            # a field added after the file was written: the value of the files before it
            for key, field in stored.items():
                if key not in state and getattr(field, "before", None) is not None:
                    setattr(est, key, field.before())
            missing = sorted(k for k in set(stored) - set(state)
                             if getattr(stored[k], "before", None) is None)
            if missing:
                raise self.error(where, f"({name}) is fitted but lacks {missing}")
        symbols = {}
        values = {}
        def rank(key):  # scalars first (shapes and bounds refer to them), then arrays
            f = stored[key]
            if isinstance(f, (Array, fmt.ArrayList, Sparse)):
                return 2
            return 1 if isinstance(getattr(f, "low", None), str) or \
                isinstance(getattr(f, "high", None), str) else 0

        for key in sorted(state, key=rank):
            values[key] = self.field(stored[key], state[key], f"{where}.{key}", symbols,
                                     values, params)
        for key, value in values.items():
            setattr(est, key, value)
        if state:
            for key, field in schema.items():
                if isinstance(field, Transient) and field.factory is not None:
                    setattr(est, key, field.factory())
        try:
            validate_fitted_params(est)
            if state and hasattr(est, "_spacp_check_state"):
                est._spacp_check_state()
            if state:
                for key, field in schema.items():
                    if isinstance(field, Derived):
                        setattr(est, key, getattr(est, field.method)())
        except ModelFileError:
            raise
        except Exception as exc:
            raise self.error(where, f"({name}) is not a valid {name}: {exc}") from None

    def symbol(self, sym, symbols, values, params, where):
        if isinstance(sym, int):
            return sym
        for source in (symbols, values, params):
            if sym in source:
                value = source[sym]
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    raise self.error(where, f"depends on {sym}={fmt._short(value)}, which is "
                                     "not a non-negative int")
                return value
        return None

    def dims(self, shape, spec, symbols, values, params, where, dtype_name):
        if len(shape) != len(spec):
            raise self.error(where, f"has shape {tuple(shape)}; expected {len(spec)} "
                             f"dimensions ({', '.join(map(str, spec))}) of {dtype_name}")
        for n, s in zip(shape, spec):
            want = self.symbol(s, symbols, values, params, where)
            if want is None:
                symbols[s] = n
            elif want != n:  # a symbol's value named; a literal dimension shows as it is
                raise self.error(where, f"has shape {tuple(shape)}; expected "
                                 f"({', '.join(map(str, spec))})"
                                 + ("" if isinstance(s, int) else f" with {s}={want}"))

    def listed(self, raw, key, field, where):
        """The list a list field's manifest entry ``{key: [...]}`` holds, refused when the
        entry is of another form or the list longer than ``field.max_length``."""
        if not isinstance(raw, dict) or set(raw) != {key} or not isinstance(raw[key], list):
            raise self.error(where, f"is {fmt._short(raw)}; expected a list of {key}")
        if field.max_length is not None and len(raw[key]) > field.max_length:
            raise self.error(where, f"holds {len(raw[key])} {key}; at most "
                             f"{field.max_length} are allowed")
        return raw[key]

    def entry(self, ref, where):
        if not isinstance(ref, dict) or set(ref) != {"array"} or ref["array"] not in self.table:
            raise self.error(where, f"is {fmt._short(ref)}; expected a reference "
                             "{\"array\": NAME} to an array of the table")
        name = ref["array"]
        if name in self.used:
            raise self.error(where, f"refers to array {name!r}, already used elsewhere")
        self.used.add(name)
        e = self.table[name]
        return e["member"], np.dtype(e["dtype"]), e["shape"]

    def check_dtype(self, stored, want, where):
        """The stored dtype is the schema's, or for integers any integer dtype (spacp
        stores integer arrays in the smallest that holds their values)."""
        if stored.newbyteorder("<") == want.newbyteorder("<"):
            return
        if not (stored.kind in "iu" and want.kind in "iu"):
            raise self.error(where, f"is an array of {stored}; expected {want}")

    def widen(self, arr, want, where):
        """An integer array stored narrower, in the schema's dtype (its values checked to
        fit, so that nothing wraps around)."""
        if arr.dtype == want:
            return arr
        info = np.iinfo(want)
        if arr.size and (int(arr.min()) < info.min or int(arr.max()) > info.max):
            raise self.error(where, f"holds values beyond {want}")
        return arr.astype(want)

    def read(self, member, dtype, shape, index=False):
        """An array of the file; with ``mmap_mode="r"`` a large one stays a view of the
        mapped file, unless it holds indices (``index``): those are always copied, so that
        their checked range cannot change under a compiled kernel if the file is rewritten
        in place later."""
        big = math.prod(shape) * dtype.itemsize >= _MMAP_MIN_BYTES
        return self.archive.array(member, dtype, shape,
                                  copy=not (self.mmap_mode == "r" and big and not index))

    def bound(self, sym, symbols, values, params, where):
        if sym is None:
            return None
        value = self.symbol(sym, symbols, values, params, where)
        if value is None:
            raise self.error(where, f"is bounded by {sym}, which the state does not give")
        return value

    def bounds(self, arr, low, high, symbols, values, params, where):
        if arr.size == 0 or (low is None and high is None):
            return
        lo, hi = int(arr.min()), int(arr.max())
        low = self.bound(low, symbols, values, params, where)
        high = self.bound(high, symbols, values, params, where)
        if (low is not None and lo < low) or (high is not None and hi >= high):
            raise self.error(where, f"holds values in [{lo}, {hi}]; they must lie in "
                             f"[{'-inf' if low is None else low}, "
                             f"{'inf' if high is None else high})")

    def field(self, field, raw, where, symbols, values, params):
        if raw is None:
            if field.optional:
                return None
            raise self.error(where, "is missing (null)")
        if isinstance(field, Array):
            member, dtype, shape = self.entry(raw, where)
            self.check_dtype(dtype, field.dtype, where)
            self.dims(shape, field.shape, symbols, values, params, where, field.dtype)
            index = field.low is not None or field.high is not None
            arr = self.widen(self.read(member, dtype, shape, index), field.dtype, where)
            self.bounds(arr, field.low, field.high, symbols, values, params, where)
            return arr
        if isinstance(field, Sparse):
            return self.sparse(field, raw, where, symbols, values, params)
        if isinstance(field, fmt.ArrayList):
            # every element binds its own dimensions (the symbols start afresh)
            return [self.field(field.element, r, f"{where}[{i}]", {}, values, params)
                    for i, r in enumerate(self.listed(raw, "arrays", field, where))]
        if isinstance(field, NestedList):
            return [self.field(Nested(field.classes), {"estimator": e}, f"{where}[{i}]",
                               symbols, values, params)
                    for i, e in enumerate(self.listed(raw, "estimators", field, where))]
        if isinstance(field, Nested):
            if not isinstance(raw, dict) or set(raw) != {"estimator"}:
                raise self.error(where, f"is {fmt._short(raw)}; expected an estimator")
            inner = raw["estimator"]
            kind = inner.get("class") if isinstance(inner, dict) else None
            if fmt.registered_class(kind) is None:
                return self.estimator(inner, where)  # refused, naming the class
            if field.classes is not None and kind not in field.classes:
                raise self.error(where, f"is a {fmt._short(kind)}; expected "
                                 f"{' or '.join(field.classes)}")
            return self.estimator(raw["estimator"], where)
        value = fmt.decode_value(raw, f"{self.path}: {where}")
        if isinstance(field, Scalar):
            kinds = {"int": int, "float": (int, float), "bool": bool, "str": str}
            ok = isinstance(value, kinds[field.kind]) and (
                field.kind == "bool" or not isinstance(value, bool))
            if not ok:
                raise self.error(where, f"is {fmt._short(raw)}; expected a {field.kind}")
            if field.kind in ("int", "float"):
                low = self.bound(field.low, symbols, values, params, where)
                high = self.bound(field.high, symbols, values, params, where)
                if (low is not None and value < low) or (high is not None and value >= high):
                    raise self.error(where, f"is {value}; it must lie in "
                                     f"[{'-inf' if low is None else low}, "
                                     f"{'inf' if high is None else high})")
            if field.kind == "float":
                value = float(value)
        return value

    def sparse(self, field, raw, where, symbols, values, params):
        from scipy import sparse  # light: only for sparse state

        inner = raw.get("csr") if isinstance(raw, dict) and set(raw) == {"csr"} else None
        if not isinstance(inner, dict) or set(inner) != {"data", "indices", "indptr", "shape"}:
            raise self.error(where, f"is {fmt._short(raw)}; expected a CSR matrix")
        shape = inner["shape"]
        if not (isinstance(shape, list) and len(shape) == 2 and all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)):
            raise self.error(where, f"has the shape {fmt._short(shape)}")
        self.dims(shape, field.shape, symbols, values, params, where, "a sparse matrix")
        parts = {}
        for key in ("data", "indices", "indptr"):
            member, dtype, dshape = self.entry({"array": inner[key]}
                                               if isinstance(inner[key], str) else inner[key],
                                               f"{where}.{key}")
            if key == "data":
                self.check_dtype(dtype, field.dtype, f"{where}.{key}")
            if key != "data" and dtype.str not in ("<i4", "<i8"):
                raise self.error(f"{where}.{key}", f"is an array of {dtype}; expected int32 "
                                 "or int64")
            if len(dshape) != 1:
                raise self.error(f"{where}.{key}", f"has shape {tuple(dshape)}; expected 1-D")
            parts[key] = (member, dtype, dshape)
        n_rows, n_cols = shape
        nnz = parts["data"][2][0]
        if parts["indices"][2][0] != nnz or parts["indptr"][2][0] != n_rows + 1:
            raise self.error(where, f"has {nnz} values, {parts['indices'][2][0]} indices and "
                             f"{parts['indptr'][2][0]} row pointers; a CSR matrix of {n_rows} "
                             f"rows needs as many indices as values and {n_rows + 1} pointers")
        data, indices, indptr = (self.read(*parts[k], index=k != "data")
                                 for k in ("data", "indices", "indptr"))
        data = self.widen(data, field.dtype, f"{where}.data")
        if indptr[0] != 0 or indptr[-1] != nnz or (np.diff(indptr) < 0).any():
            raise self.error(where, "has row pointers that do not rise from 0 to the number "
                             "of values")
        self.bounds(indices, 0, n_cols, symbols, values, params, f"{where}.indices")
        m = sparse.csr_matrix((n_rows, n_cols), dtype=data.dtype)
        m.data, m.indices, m.indptr = data, indices, indptr
        return m


def load(path, *, trust_pickle=False, mmap_mode=None):
    """Load a model saved by :func:`save`; nothing in the file is executed.

    The file's checksum, format version, every class name (against the list of spacp's
    own classes), every parameter, and every array's dtype, shape and index range
    (against what its class expects) are checked: a damaged or tampered file is a
    :class:`~spacp.ModelFileError` naming the file and what is wrong, never a crash later.

    Parameters
    ----------
    path : str or path
    trust_pickle : bool, default=False
        Also load a model file written before spacp's safe format (a joblib pickle).
        **Loading a pickle runs code from the file**: pass True only for files from a
        source you trust (``spacp convert`` turns them into the safe format once).
    mmap_mode : None or "r", default=None
        "r": arrays of 1 MB and more (word patches, node centres) are read-only
        memory maps of the file instead of copies, shared by every process that loads it
        (index arrays are still copied). The file must then not be rewritten in place
        while the model is in use (``spacp.save`` replaces files atomically, which is safe).

    Returns
    -------
    estimator

    Raises
    ------
    ModelFileError
        The file is not a valid spacp model file (truncated, damaged, tampered, a
        folder, empty, of an unknown kind).
    IncompatibleModelError
        A later format version, or an old pickle without ``trust_pickle``.
    FileNotFoundError
        There is no file at ``path``.

    Examples
    --------
    >>> import tempfile, os
    >>> import spacp
    >>> path = os.path.join(tempfile.mkdtemp(), "model.spacp")
    >>> _ = spacp.save(spacp.TranslationDictionary(mass=0.5), path)
    >>> spacp.load(path).mass
    0.5
    """
    if mmap_mode not in (None, "r"):
        raise ValueError(f"mmap_mode must be None or 'r', got {mmap_mode!r}")
    path = _check_path(path)
    if trust_pickle:
        with open(path, "rb") as fh:
            if fh.read(4) != b"PK\x03\x04":
                return _load_pickle(path)
    buf, archive, manifest = _open(path)
    try:
        reader = _Reader(path, archive, manifest, mmap_mode)
        model = reader.estimator(manifest["model"], "model")
        if reader.used != set(manifest["arrays"]):
            raise ModelFileError(f"{path}: arrays {sorted(set(manifest['arrays']) - reader.used)}"
                                 " are in the table but no estimator uses them")
    except RecursionError:
        raise ModelFileError(f"{path}: the manifest nests too deeply") from None
    finally:
        del archive
        if mmap_mode is None:
            try:
                buf.close()
            except BufferError:  # a view is still alive somewhere: the mmap closes with it
                pass
    return model


def read_manifest(path):
    """What a model file holds, without loading its arrays: the parsed manifest.

    Parameters
    ----------
    path : str or path

    Returns
    -------
    dict
        ``format_version``, ``spacp_version`` (the version that wrote it), ``training``
        (a summary of the training data as a dict, or None), ``model`` (the estimator tree: class,
        params, state) and ``arrays`` (every array's member, dtype and shape); also
        ``file_bytes``.

    Examples
    --------
    >>> import tempfile, os
    >>> import spacp
    >>> from spacp.persistence import read_manifest
    >>> path = os.path.join(tempfile.mkdtemp(), "model.spacp")
    >>> _ = spacp.save(spacp.TranslationDictionary(mass=0.5), path)
    >>> m = read_manifest(path)
    >>> m["format_version"], m["model"]["class"], m["model"]["params"]["mass"]
    (1, 'TranslationDictionary', 0.5)
    """
    buf, archive, manifest = _open(path)
    manifest["file_bytes"] = len(buf)
    del archive
    buf.close()
    return manifest


def convert(source, destination, *, trust_pickle=False):
    """Rewrite a model file in the current format (an old pickle needs ``trust_pickle``).

    A file already in spacp's format keeps its training summary. ``destination`` may be
    ``source`` itself: it is replaced atomically, after the model has been read.

    Parameters
    ----------
    source, destination : str or path
    trust_pickle : bool, default=False
        Needed to read a pickle: **it runs code from the file**.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, os, joblib
    >>> import spacp
    >>> from spacp.persistence import convert
    >>> d = tempfile.mkdtemp()
    >>> old = os.path.join(d, "old.spacp")
    >>> _ = joblib.dump({"format": "spacp-model", "spacp_version": spacp.__version__,
    ...                  "model": spacp.TranslationDictionary(mass=0.25)}, old)
    >>> new = convert(old, os.path.join(d, "new.spacp"), trust_pickle=True)
    >>> spacp.load(new).mass
    0.25
    """
    model = load(source, trust_pickle=trust_pickle)
    with open(_check_path(source), "rb") as fh:
        safe = fh.read(4) == b"PK\x03\x04"
    # a file already in the safe format keeps its training summary (a pickle has none)
    training = read_manifest(source)["training"] if safe else None
    return save(model, destination, training=training)

