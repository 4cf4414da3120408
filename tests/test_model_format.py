"""The model file format (issue #22): data only, checked on load, stable across versions."""

import hashlib
import io
import json
import math
import os
import pickle
import re
import struct
import tracemalloc
import zipfile
from pathlib import Path

import joblib
import numpy as np
import pytest
from scipy import sparse

import spacp
from spacp import _model_format as fmt
from spacp.cli import main
from spacp.datasets import make_route
from spacp.persistence import IncompatibleModelError, ModelFileError, read_manifest
from spacp.place_recognition import BriefGist, FabMap, SeqSLAM

DATA = Path(__file__).parent / "data"
COMMITTED = DATA / "model-format-1.spacp"
COMMITTED_IO = DATA / "model-format-1-io.npz"
COMMITTED_DIGEST = "4abaa943192090d72174709eb51e4a5afa912b6dbee62acda8c915d23cd9bb16"


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=8, image_size=(32, 48), conditions=("summer", "winter"),
                      random_state=0)


@pytest.fixture(scope="module")
def acp(route):
    return spacp.AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=8).fit(
        list(route["summer"]), list(route["winter"]))


@pytest.fixture(scope="module")
def model_file(acp, tmp_path_factory):
    return spacp.save(acp, tmp_path_factory.mktemp("model") / "m.spacp")


# ----------------------------------------------------------------- helpers: raw files
def read_raw(path):
    """(manifest, {member: array}) of a model file, read without spacp's loader."""
    with zipfile.ZipFile(path) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        arrays = {n: np.load(io.BytesIO(zf.read(n)), allow_pickle=False)
                  for n in zf.namelist() if n != "manifest.json"}
    return manifest, arrays


def write_raw(path, manifest, members):
    """A sealed file of ``manifest`` and raw members (bytes, or arrays written as spacp
    writes them): what a tamperer with spacp's source can make."""
    arrays = {k: v for k, v in members.items() if isinstance(v, np.ndarray)}
    with open(path, "w+b") as fh:
        fmt.write_archive(fh, manifest, arrays)
    raw = {k: v for k, v in members.items() if not isinstance(v, np.ndarray)}
    if raw:  # append raw members by rewriting the archive with zipfile
        with zipfile.ZipFile(path) as zf:
            kept = {n: zf.read(n) for n in zf.namelist()}
        kept.update(raw)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
            for name, data in kept.items():
                zf.writestr(name, data)
            zf.comment = fmt.COMMENT_PREFIX + b"00000000"
    with open(path, "r+b") as fh:
        fmt.seal(fh)
    return path


def tampered(src, dst, edit):
    manifest, arrays = read_raw(src)
    edit(manifest, arrays)
    return write_raw(dst, manifest, arrays)


class Evil:
    """Pickles to a call that creates ``marker`` (the issue's __reduce__ payload)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"echo PWNED > {self.marker}",))


# -------------------------------------------------------------------- round trips
def _same_state(a, b):
    """Every attribute of two estimators equal, arrays of the same dtype, bit for bit."""
    assert type(a) is type(b)
    assert a.get_params(deep=False).keys() == b.get_params(deep=False).keys()
    for key, value in vars(a).items():
        if key in ("_cache", "_patch_cache"):
            continue
        other = vars(b)[key]
        if isinstance(value, np.ndarray):
            assert value.dtype == other.dtype and value.shape == other.shape, key
            np.testing.assert_array_equal(value, other, err_msg=key)
        elif sparse.issparse(value):
            assert (value != other).nnz == 0 and value.dtype == other.dtype, key
            for part in ("data", "indices", "indptr"):
                np.testing.assert_array_equal(getattr(value, part), getattr(other, part))
                assert getattr(value, part).dtype == getattr(other, part).dtype
        elif hasattr(value, "get_params"):
            _same_state(value, other)
        else:
            assert value == other and type(value) is type(other), key


def _round_trip(est, tmp_path, name="m.spacp"):
    loaded = spacp.load(spacp.save(est, tmp_path / name))
    _same_state(est, loaded)
    return loaded


def test_predictor_and_inverse_round_trip_bit_identically(acp, route, tmp_path):
    X = list(route["summer"])[:3]
    loaded = _round_trip(acp, tmp_path)
    for a, b in zip(acp.predict(X), loaded.predict(X)):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(acp.word_images(X, "target"), loaded.word_images(X, "target")):
        np.testing.assert_array_equal(a, b)
    inv = acp.inverse()
    inv_loaded = _round_trip(inv, tmp_path, "inv.spacp")
    W = list(route["winter"])[:3]
    for a, b in zip(inv.predict(W), inv_loaded.predict(W)):
        np.testing.assert_array_equal(a, b)
    # the same model gives the same bytes (a prediction folder's record of the model holds)
    assert spacp.save(acp, tmp_path / "again.spacp").read_bytes() == \
        (tmp_path / "m.spacp").read_bytes()


def test_every_stage_round_trips(acp, route, tmp_path):
    image = route["summer"][0]
    seg = _round_trip(acp.segmenter_, tmp_path, "seg.spacp")
    np.testing.assert_array_equal(seg.transform(image).labels,
                                  acp.segmenter_.transform(image).labels)
    desc = _round_trip(acp.descriptor_, tmp_path, "desc.spacp")
    s = acp.segmenter_.transform(image)
    np.testing.assert_array_equal(desc.transform(s), acp.descriptor_.transform(s))
    voc = _round_trip(acp.vocabulary_source_, tmp_path, "voc.spacp")
    D = np.random.default_rng(0).random((200, 159)).astype(np.float32)
    np.testing.assert_array_equal(voc.predict(D), acp.vocabulary_source_.predict(D))
    dic = _round_trip(acp.dictionary_, tmp_path, "dict.spacp")
    for mass in (1.0, 0.5, "wta"):
        assert (dic.translation_matrix(mass) != acp.dictionary_.translation_matrix(mass)).nnz == 0
    # unfitted estimators, and a vocabulary fitted on a plain array (no patches)
    for est in (spacp.AppearanceChangePredictor(), spacp.HierarchicalVocabulary(n_words=5),
                spacp.HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(D)):
        _round_trip(est, tmp_path, "x.spacp")


@pytest.mark.parametrize("make", [
    lambda: SeqSLAM(ds=3, match_window=1),
    lambda: BriefGist(n_tiles=2),
    lambda: FabMap(n_words=16, image_width=48, random_state=0),
], ids=["SeqSLAM", "BriefGist", "FabMap"])
def test_every_matcher_round_trips_with_its_database(make, route, tmp_path):
    matcher = make().fit(list(route["winter"]))
    loaded = _round_trip(matcher, tmp_path)
    queries = list(route["summer"])
    np.testing.assert_array_equal(loaded.decision_function(queries),
                                  matcher.decision_function(queries))
    if isinstance(matcher, FabMap):
        _round_trip(matcher.tree_, tmp_path, "tree.spacp")


def test_every_registered_class_declares_a_schema():
    for name in fmt.REGISTRY:
        cls = fmt.registered_class(name)
        assert cls is not None and isinstance(cls._spacp_state, dict), name


def test_memory_mapped_load_predicts_the_same(acp, route, tmp_path):
    big = spacp.AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8, vocabulary__patch_size=128)
    big.fit(list(route["summer"])[:3], list(route["winter"])[:3])  # 8 x 128 x 128 x 3 floats
    path = spacp.save(big, tmp_path / "big.spacp")
    mapped = spacp.load(path, mmap_mode="r")
    patches = mapped.vocabulary_target_.word_patches_
    assert not patches.flags.writeable and not patches.flags.owndata
    assert mapped.vocabulary_target_.node_word_.flags.writeable  # small arrays are copies
    X = list(route["summer"])[3:5]
    for a, b in zip(big.predict(X), mapped.predict(X)):
        np.testing.assert_array_equal(a, b)
    # every array's data starts at a multiple of 64 bytes of the file
    data = path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist()[1:]:
            start = info.header_offset + 30 + len(info.filename) + len(info.extra)
            (hlen,) = struct.unpack_from("<H", data, start + 8)
            assert (start + 10 + hlen) % 64 == 0, info.filename
    with pytest.raises(ValueError, match="mmap_mode"):
        spacp.load(path, mmap_mode="r+")


# ------------------------------------------------- the committed file, forever
def test_the_committed_model_file_loads_and_predicts_as_recorded():
    model = spacp.load(COMMITTED)
    recorded = np.load(COMMITTED_IO, allow_pickle=False)
    pred = np.stack(model.predict(list(recorded["inputs"])))
    np.testing.assert_array_equal(pred, recorded["predictions"])
    assert hashlib.sha256(pred.tobytes()).hexdigest() == COMMITTED_DIGEST
    m = read_manifest(COMMITTED)
    assert m["format_version"] == 1 and m["spacp_version"] == "0.1.0"
    assert COMMITTED.stat().st_size < 64_000


# ----------------------------------------------------------------- refused: code
def test_the_issues_pickle_is_refused_and_nothing_runs(tmp_path, acp, route, capsys):
    marker = tmp_path / "pwned.txt"
    evil = tmp_path / "evil.spacp"
    joblib.dump({"format": "spacp-model", "spacp_version": "0.1.0", "model": Evil(marker)},
                evil)
    with pytest.raises(IncompatibleModelError, match=r"trust_pickle=True.*spacp convert"):
        spacp.load(evil)
    for argv in (["predict", str(evil), str(tmp_path / "in"), str(tmp_path / "out")],
                 ["evaluate", "--database", "x", "--queries", "y", "--model", str(evil)],
                 ["info", str(evil)], ["convert", str(evil), str(tmp_path / "new.spacp")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "--trust-pickle" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists() and not (tmp_path / "out").exists()
    # a compressed joblib pickle is recognised as one too
    joblib.dump({"format": "spacp-model", "model": Evil(marker)}, tmp_path / "z.spacp",
                compress=3)
    with pytest.raises(IncompatibleModelError, match="pickle"):
        spacp.load(tmp_path / "z.spacp")
    assert not marker.exists()


def test_old_pickles_load_and_convert_with_explicit_trust(acp, route, tmp_path, capsys):
    old = tmp_path / "old.spacp"
    joblib.dump({"format": "spacp-model", "spacp_version": spacp.__version__, "model": acp},
                old)
    with pytest.raises(IncompatibleModelError):
        spacp.load(old)
    X = list(route["summer"])[:2]
    expected = acp.predict(X)
    for a, b in zip(spacp.load(old, trust_pickle=True).predict(X), expected):
        np.testing.assert_array_equal(a, b)
    new = tmp_path / "new.spacp"
    assert main(["convert", str(old), str(new)]) == 2 and not new.exists()
    assert main(["convert", str(old), str(new), "--trust-pickle"]) == 0
    for a, b in zip(spacp.load(new).predict(X), expected):
        np.testing.assert_array_equal(a, b)
    capsys.readouterr()
    assert main(["predict", str(old), str(tmp_path / "nowhere"), str(tmp_path / "o")]) == 2
    assert "--trust-pickle" in capsys.readouterr().err
    from spacp._io import write_image
    from spacp.datasets import load_sequence

    for i, image in enumerate(X):
        write_image(tmp_path / "in" / f"{i:05d}.png", image)
    assert main(["predict", str(old), str(tmp_path / "in"), str(tmp_path / "o"), "--quiet",
                 "--trust-pickle"]) == 0
    for a, b in zip(load_sequence(tmp_path / "o"), expected):
        np.testing.assert_array_equal(a, b)
    joblib.dump({"format": "spacp-model", "spacp_version": "0.0.1", "model": acp},
                tmp_path / "older.spacp")
    with pytest.raises(IncompatibleModelError, match="written by spacp 0.0.1"):
        spacp.load(tmp_path / "older.spacp", trust_pickle=True)


def test_saving_refuses_what_the_format_cannot_hold(acp, route, tmp_path):
    class MySegmenter(spacp.SuperpixelSegmenter):
        pass

    mine = spacp.AppearanceChangePredictor(segmenter=MySegmenter(n_segments=20))
    path = tmp_path / "m.spacp"
    path.write_bytes(b"before")
    with pytest.raises(ValueError, match=r"MySegmenter.*not one of spacp's own.*joblib"):
        spacp.save(mine, path)
    marker = tmp_path / "pwned.txt"
    with pytest.raises(ValueError, match="Evil"):  # a parameter: never pickled silently
        spacp.save(spacp.TranslationDictionary(mass=Evil(marker)), path)
    with pytest.raises(ValueError, match="RandomState"):
        spacp.save(spacp.HierarchicalVocabulary(random_state=np.random.RandomState(0)), path)
    with pytest.raises(ValueError, match="not one of spacp's own"):
        spacp.save({"a": 1}, path)
    odd = spacp.load(spacp.save(acp, tmp_path / "ok.spacp"))
    odd.extra_ = 1  # state the format does not describe
    with pytest.raises(ValueError, match="extra_"):
        spacp.save(odd, path)
    assert path.read_bytes() == b"before" and not marker.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.spacp", "ok.spacp"]


def test_payloads_inside_a_model_file_are_refused_and_nothing_runs(model_file, tmp_path):
    marker = tmp_path / "pwned.txt"
    payload = pickle.dumps(Evil(marker))

    def param(manifest, arrays):  # a "value" that a pickle-minded loader would unpickle
        manifest["model"]["params"]["random_state"] = {"pickle": payload.hex()}

    def class_name(name):
        def edit(manifest, arrays):
            manifest["model"]["state"]["dictionary_"]["estimator"]["class"] = name
        return edit

    def nested_class(manifest, arrays):
        manifest["model"]["params"]["segmenter"] = {"estimator": {
            "class": "os.system", "params": {"command": f"echo PWNED > {marker}"},
            "state": {}}}

    def object_dtype(manifest, arrays):
        name = "model.dictionary_.source_fallback_"
        manifest["arrays"][name]["dtype"] = "|O"

    cases = [("param", param, "not a value of the model format"),
             ("os.system", class_name("os.system"), "not one of spacp's classes"),
             ("posix.system", class_name("posix.system"), "not one of spacp's classes"),
             ("__reduce__", class_name("__reduce__"), "not one of spacp's classes"),
             ("nested", nested_class, "not one of spacp's classes"),
             ("object dtype", object_dtype, "dtype")]
    for name, edit, message in cases:
        path = tampered(model_file, tmp_path / f"{name}.spacp", edit)
        with pytest.raises(ModelFileError, match=message):
            spacp.load(path)
    # an .npy member of object dtype holding the pickle (as np.save(allow_pickle=True) makes)
    manifest, arrays = read_raw(model_file)
    member = "model.dictionary_.source_fallback_.npy"
    buf = io.BytesIO()
    np.save(buf, np.array([Evil(marker)], dtype=object), allow_pickle=True)
    arrays[member] = buf.getvalue()
    path = write_raw(tmp_path / "npy.spacp", manifest, arrays)
    with pytest.raises(ModelFileError, match="object and other dtypes are refused"):
        spacp.load(path)
    manifest["arrays"]["model.dictionary_.source_fallback_"].update(dtype="|O", shape=[1])
    path = write_raw(tmp_path / "npy2.spacp", manifest, arrays)
    with pytest.raises(ModelFileError, match="dtype"):
        spacp.load(path)
    assert not marker.exists()


# --------------------------------------------------------------- refused: damage
def _edit_array(name, fn):
    def edit(manifest, arrays):
        member = name + ".npy"
        arrays[member] = fn(arrays[member])
        manifest["arrays"][name].update(dtype=arrays[member].dtype.str,
                                        shape=list(arrays[member].shape))
    return edit


def _set(value):
    def fn(a):
        a = a.astype(np.int64 if a.dtype.kind in "iu" else a.dtype)
        a.flat[0] = value
        return a
    return fn


VOC = "model.vocabulary_source_"
TAMPERED = [
    ("wrong shape", _edit_array(f"{VOC}.node_centers_", lambda a: a[:, :-1].copy()),
     r"node_centers_ has shape \(15, 158\); expected \(n_nodes, n_features_in_\) with "
     "n_features_in_=159"),
    ("patches of another size", _edit_array(f"{VOC}.word_patches_", lambda a: a[:, :4, :4]),
     "patch_size=8"),
    ("wrong dtype", _edit_array(f"{VOC}.node_centers_", lambda a: a.astype(np.float64)),
     "node_centers_ is an array of float64; expected float32"),
    ("child out of range", _edit_array(f"{VOC}.node_first_child_", _set(10 ** 9)),
     r"node_first_child_ holds values in \[.*, 1000000000\]; they must lie in \[0, 15\)"),
    ("word out of range", _edit_array(f"{VOC}.node_word_", _set(-7)),
     r"node_word_ holds values in \[-7"),
    ("a cycle in the tree", _edit_array(f"{VOC}.node_first_child_", _set(0)),
     "do not describe a tree"),
    ("NaN centres", _edit_array(f"{VOC}.node_centers_", _set(np.nan)), "NaN"),
    ("dictionary column out of range",
     _edit_array("model.dictionary_.counts_.indices", _set(99)), r"must lie in \[0, 8\)"),
    ("dictionary rows", _edit_array("model.dictionary_.counts_.indptr", _set(3)),
     "row pointers"),
    ("huge declared size", lambda m, a: m["arrays"][f"{VOC}.word_patches_"].update(
        shape=[2 ** 40, 8, 8, 3]), r"the manifest declares dtype <f4 and shape "
     r"\(1099511627776, 8, 8, 3\)"),
    ("huge declared, consistent", lambda m, a: (
        m["arrays"][f"{VOC}.word_counts_"].update(shape=[2 ** 40]),
        m["arrays"][f"{VOC}.word_patches_"].update(shape=[2 ** 40, 8, 8, 3]),
        m["model"]["state"]["vocabulary_source_"]["estimator"]["state"].update(
            n_words_=2 ** 40)), "declares"),
    ("unknown class", lambda m, a: m["model"].update({"class": "Pipeline"}),
     "'Pipeline', which is not one of spacp's classes"),
    ("future format", lambda m, a: m.update(format_version=2, spacp_version="9.0.0"),
     "format version 2 .*spacp 9.0.0.*upgrade spacp"),
    ("unknown parameter", lambda m, a: m["model"]["params"].update(colour=1),
     r"unknown parameters \['colour'\]"),
    ("invalid parameter", lambda m, a: m["model"]["params"]["segmenter"]["estimator"][
        "params"].update(n_segments="many"), "n_segments"),
    ("missing state", lambda m, a: m["model"]["state"].pop("dictionary_"),
     r"lacks \['dictionary_'\]"),
    ("words disagree", lambda m, a: m["model"]["state"]["dictionary_"]["estimator"][
        "state"].update(n_source_words_=9), "n_source_words_=9|9"),
    ("not a spacp manifest", lambda m, a: m.update(format="other"), "not a spacp model"),
]


@pytest.mark.parametrize("name, edit, message", TAMPERED, ids=[c[0] for c in TAMPERED])
def test_tampered_files_give_their_own_clear_error(name, edit, message, model_file, tmp_path):
    path = tampered(model_file, tmp_path / "t.spacp", edit)
    tracemalloc.start()
    try:
        with pytest.raises(ModelFileError, match=message) as exc:
            spacp.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(path) in str(exc.value)
    assert peak < 8 * path.stat().st_size + (1 << 20)


def test_damaged_files(model_file, tmp_path, capsys):
    data = model_file.read_bytes()
    cases = {"truncated": (data[:len(data) // 2], "truncated"),
             "one byte changed": (data[:500] + bytes([data[500] ^ 1]) + data[501:],
                                  "checksum does not match"),
             "junk": (b"not a model at all", "not a spacp model file"),
             "empty": (b"", "empty file"),
             "a plain zip": (None, "not a spacp model file")}
    for name, (content, message) in cases.items():
        path = tmp_path / f"{name}.spacp"
        if content is None:
            with zipfile.ZipFile(path, "w") as zf:
                zf.writestr("a.txt", "hello")
        else:
            path.write_bytes(content)
        with pytest.raises(ModelFileError, match=message):
            spacp.load(path)
    with pytest.raises(ModelFileError, match="is a folder, not a model file"):
        spacp.load(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing.spacp"):
        spacp.load(tmp_path / "missing.spacp")
    # issue #21 item 10 through the command line
    assert main(["predict", str(tmp_path), str(tmp_path), str(tmp_path / "o")]) == 2
    assert f"{tmp_path} is a folder, not a model file" in capsys.readouterr().err
    assert main(["predict", str(tmp_path / "empty.spacp"), str(tmp_path), "o"]) == 2
    err = capsys.readouterr().err
    assert "empty.spacp is an empty file" in err
    assert not err.rstrip().endswith(":")


# ----------------------------------------------------------------------- fuzz
def _mutate(rng, data):
    data = bytearray(data)
    kind = rng.integers(4)
    if kind == 0:  # flip bytes
        for _ in range(int(rng.integers(1, 4))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
    elif kind == 1:  # truncate
        data = data[:int(rng.integers(len(data)))]
    elif kind == 2:  # insert junk
        at = int(rng.integers(len(data)))
        data[at:at] = bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
    else:  # a large little-endian number written somewhere (a declared size)
        at = int(rng.integers(len(data) - 8))
        data[at:at + 8] = struct.pack("<Q", int(rng.integers(1, 2 ** 62)))
    return bytes(data)


def test_fuzz_random_mutations_fail_cleanly_with_bounded_memory(tmp_path, capsys):
    """Mutated copies of the committed file: as they are, every one is spacp's error (the
    file's checksum); resealed (the checksum recomputed, as a tamperer would), every one
    is spacp's error or a model that loads, and none allocates more than a small factor of
    the file's size; ``spacp info`` answers every one with exit 0 or 2."""
    data = COMMITTED.read_bytes()
    size = len(data)
    rng = np.random.default_rng(22)
    spacp.load(COMMITTED)  # imports and first-use costs outside the measurement
    outcomes = {"refused": 0, "loaded": 0}
    path = tmp_path / "f.spacp"
    for case in range(400):
        mutated = _mutate(rng, data)
        if mutated == data:
            continue
        path.write_bytes(mutated)
        resealed = case % 2 == 1
        if resealed and len(mutated) > 30:
            with open(path, "r+b") as fh:
                fh.seek(-fmt.COMMENT_LEN, 2)
                fh.write(fmt.COMMENT_PREFIX + b"00000000")
                fmt.seal(fh)
        tracemalloc.start()
        try:
            try:
                spacp.load(path)
                outcomes["loaded"] += 1
                assert resealed, f"case {case}: a mutated file loaded without its checksum"
            except ModelFileError as exc:
                assert str(path) in str(exc), exc
                outcomes["refused"] += 1
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 4 * size + (256 << 10), (case, peak, size)
        assert main(["info", str(path)]) in (0, 2)  # a clean answer, never a traceback
    assert outcomes["refused"] > 300, outcomes


# ---------------------------------------------------------------- the command line
def test_info_prints_what_a_file_holds_without_loading_it(capsys, monkeypatch):
    import spacp._model_format as mf

    def no_arrays(*args, **kwargs):
        raise AssertionError("info read an array")

    monkeypatch.setattr(mf.Archive, "array", no_arrays)
    assert main(["info", str(COMMITTED)]) == 0
    out = capsys.readouterr().out
    assert "format version 1, written by spacp 0.1.0" in out
    assert "model: AppearanceChangePredictor" in out
    assert "word_patches_: float32 array 8x8x8x3" in out
    assert "node_centers_: float32 array 15x159" in out
    assert "training: " in out and "pairs=6" in out
    assert "counts_: sparse 8x8" in out and "n_segments=20" in out


def test_predict_and_evaluate_name_the_kind_they_need(route, tmp_path, capsys):
    seq = spacp.save(SeqSLAM(ds=3, match_window=1).fit(list(route["winter"])),
                     tmp_path / "seq.spacp")
    voc = spacp.save(spacp.load(COMMITTED).vocabulary_source_, tmp_path / "voc.spacp")
    for path, kind in ((seq, "SeqSLAM"), (voc, "HierarchicalVocabulary")):
        assert main(["predict", str(path), str(tmp_path), str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert f"holds a {kind}, not an appearance change predictor" in err
        assert "spacp fit" in err
        assert main(["evaluate", "--database", str(tmp_path / "a"), "--queries",
                     str(tmp_path / "b"), "--model", str(path)]) == 2
        assert f"holds a {kind}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_fit_records_its_training_data(tmp_path):
    assert main(["route", "--out", str(tmp_path / "r"), "--n-frames", "4", "--size", "48x32",
                 "--conditions", "summer", "winter", "--quiet"]) == 0
    out = tmp_path / "m.spacp"
    assert main(["fit", "--source", str(tmp_path / "r" / "summer"), "--target",
                 str(tmp_path / "r" / "winter"), "-o", str(out), "--n-words", "4",
                 "--n-superpixels", "10", "--quiet"]) == 0
    training = read_manifest(out)["training"]
    assert training["pairs"] == 4 and training["image_size"] == "48x32"
    assert training["source"] == str(tmp_path / "r" / "summer")


@pytest.mark.parametrize("make, edit, message", [
    (lambda: SeqSLAM(ds=3, match_window=1), lambda m, a: m["model"]["params"].update(
        image_size={"tuple": [100000, 100000]}), "image_size"),
    (lambda: SeqSLAM(ds=3, match_window=1), lambda m, a: (
        m["model"]["params"].update(image_size={"tuple": [16, 32]}),
        m["model"]["state"]["feature_settings_"]["dict"].update(
            image_size={"tuple": [16, 32]})), "give 512 feature columns"),
    (lambda: BriefGist(), lambda m, a: m["model"]["params"].update(n_tiles=2),
     "n_tiles=2 but the database was fitted with n_tiles=1"),
    (lambda: FabMap(n_words=16, image_width=48, random_state=0), lambda m, a: m["model"][
        "state"]["tree_"]["estimator"]["state"]["parent_"].update(), None),
    (lambda: FabMap(n_words=16, image_width=48, random_state=0), lambda m, a: m["model"][
        "state"]["tree_"]["estimator"]["state"].update(root_=99), r"root_ is 99; it must lie "
        r"in \[0, 16\)"),
], ids=["SeqSLAM huge size", "SeqSLAM columns", "BriefGist settings", "FabMap intact",
        "FabMap root"])
def test_tampered_matchers(make, edit, message, route, tmp_path):
    path = spacp.save(make().fit(list(route["winter"])), tmp_path / "m.spacp")
    path = tampered(path, tmp_path / "t.spacp", edit)
    tracemalloc.start()
    try:
        if message is None:
            spacp.load(path)
        else:
            with pytest.raises(ModelFileError, match=message):
                spacp.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * path.stat().st_size + (1 << 20)


def test_a_model_file_names_no_cache_folder(acp, tmp_path):
    with_cache = spacp.AppearanceChangePredictor(memory=str(tmp_path / "cache"))
    assert spacp.load(spacp.save(with_cache, tmp_path / "m.spacp")).memory is None
    assert with_cache.memory == str(tmp_path / "cache")  # the saved model is not changed


def test_the_documented_layout_is_enough_to_read_a_model_without_spacp():
    """docs/model-format.md's layout, followed by hand (the ZIP's local headers, the .npy
    headers, the tree and the dictionary), gives spacp's words and translations."""
    import ast
    import zlib

    data = COMMITTED.read_bytes()
    assert data[-20:-8] == b"spacp-crc32:"
    assert int(data[-8:], 16) == zlib.crc32(data[:-8])
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        offsets = {i.filename: i.header_offset for i in zf.infolist()}

    def member(name):
        at = offsets[name]
        assert data[at:at + 4] == b"PK\x03\x04" and struct.unpack_from("<H", data, at + 8)[0] == 0
        name_len, extra_len = struct.unpack_from("<HH", data, at + 26)
        return at + 30 + name_len + extra_len

    start = member("manifest.json")
    (size,) = struct.unpack_from("<L", data, offsets["manifest.json"] + 22)
    manifest = json.loads(data[start:start + size])

    def array(name):
        start = member(manifest["arrays"][name]["member"])
        assert data[start:start + 8] == b"\x93NUMPY\x01\x00"
        (hlen,) = struct.unpack_from("<H", data, start + 8)
        header = ast.literal_eval(data[start + 10:start + 10 + hlen].decode("latin1"))
        assert (start + 10 + hlen) % 64 == 0 and not header["fortran_order"]
        count = int(np.prod(header["shape"]))
        return np.frombuffer(data, np.dtype(header["descr"]), count,
                             start + 10 + hlen).reshape(header["shape"])

    voc = "model.vocabulary_source_"
    centres = array(f"{voc}.node_centers_")
    first, n_children = array(f"{voc}.node_first_child_"), array(f"{voc}.node_n_children_")
    word_of = array(f"{voc}.node_word_")

    def word(x):
        node = 0
        while n_children[node] > 0:
            children = range(int(first[node]), int(first[node]) + int(n_children[node]))
            node = min(children, key=lambda c: float(((centres[c] - x) ** 2).sum()))
        return int(word_of[node])

    model = spacp.load(COMMITTED)
    X = np.random.default_rng(0).random((50, centres.shape[1])).astype(np.float32)
    assert [word(x) for x in X] == model.vocabulary_source_.predict(X).tolist()
    d = "model.dictionary_.counts_"
    csr = manifest["model"]["state"]["dictionary_"]["estimator"]["state"]["counts_"]["csr"]
    values, columns, rows = (array(f"{d}.{k}").astype(np.int64)
                             for k in ("data", "indices", "indptr"))
    fallback = array("model.dictionary_.source_fallback_").astype(np.int64)
    T = np.zeros(csr["shape"])
    for a in range(csr["shape"][0]):
        r = fallback[a]
        if r < 0:
            continue
        T[a, columns[rows[r]:rows[r + 1]]] = values[rows[r]:rows[r + 1]]
        T[a] /= T[a].sum()
    expected = model.dictionary_.translation_matrix(1.0).toarray()
    seen = fallback >= 0
    np.testing.assert_allclose(T[seen], expected[seen], rtol=1e-12)
    patches = array("model.vocabulary_target_.word_patches_")
    np.testing.assert_array_equal(patches, model.vocabulary_target_.word_patches_)


def test_a_parameter_added_later_takes_the_value_older_files_predicted_with(acp, tmp_path):
    """The committed file predates ``dither``: it loads with dither=False (and predicts as
    recorded, above); a file written now keeps the value it was saved with."""
    assert spacp.load(COMMITTED).dither is False
    assert acp.dither is True  # today's default
    try:
        for value in (True, False):
            path = spacp.save(acp.set_params(dither=value), tmp_path / f"d{value}.spacp")
            assert spacp.load(path).dither is value
    finally:
        acp.set_params(dither=True)


# ------------------------------------------------- hostile files (review of issue #22)
def _raw_member(manifest, arrays, name, shape):
    """Replace array ``name`` by a raw .npy member that declares ``shape`` and holds no data
    (consistent with its header, as a tamperer writes it)."""
    entry = manifest["arrays"][name]
    entry["shape"] = list(shape)
    arrays[name + ".npy"] = fmt.npy_header(np.dtype(entry["dtype"]), shape)


@pytest.mark.parametrize("dims", [2 ** 62, 2 ** 70], ids=["2^62", "2^70"])
def test_an_empty_array_with_a_dimension_beyond_numpy_is_refused(dims, model_file, tmp_path,
                                                                  capsys):
    """Shape (0, 2**70): zero bytes of data, so no size check catches it, and numpy's reshape
    raised its own "Maximum allowed dimension exceeded" naming no file."""
    def edit(m, a):
        m["model"]["state"]["vocabulary_source_"]["estimator"]["state"]["n_features_in_"] = dims
        _raw_member(m, a, f"{VOC}.node_centers_", (0, dims))
        for part in ("node_first_child_", "node_n_children_", "node_word_"):
            _raw_member(m, a, f"{VOC}.{part}", (0,))

    path = tampered(model_file, tmp_path / "t.spacp", edit)
    with pytest.raises(ModelFileError, match=r"node_centers_' declares the shape \[0, \d+\], "
                       "beyond what any array can have") as exc:
        spacp.load(path)
    assert str(path) in str(exc.value)
    assert main(["info", str(path)]) == 2
    assert "beyond what any array can have" in capsys.readouterr().err


def test_info_refuses_a_declared_shape_its_member_does_not_hold(model_file, tmp_path, capsys):
    """A shape of 2**32 x 2**32 wrapped around to 0 bytes in numpy's product, so `spacp info`
    printed a wrong total and exit code 0; a shape its member does not hold is refused too."""
    for shape, message in (((2 ** 32, 2 ** 32), r"declares the shape \[4294967296, 4294967296\], "
                            "beyond what any array can have"),
                           ((2 ** 20, 2 ** 20), r"word_counts_' declares \|u1 \[1048576, 1048576\],"
                            r" 1,099,511,627,904 bytes with its header; its member holds 128")):
        def edit(m, a):
            _raw_member(m, a, f"{VOC}.word_counts_", shape)

        path = tampered(model_file, tmp_path / "t.spacp", edit)
        assert main(["info", str(path)]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and re.search(message, err), err
        with pytest.raises(ModelFileError, match=message):
            spacp.load(path)
    assert main(["info", str(model_file)]) == 0
    total = sum(math.prod(e["shape"]) * np.dtype(e["dtype"]).itemsize
                for e in read_manifest(model_file)["arrays"].values())
    assert f"{total:,} bytes of array data" in capsys.readouterr().out


@pytest.mark.parametrize("where", ["training", "parameter", "estimators"])
def test_a_deeply_nested_manifest_is_refused_before_anything_recurses(where, model_file, tmp_path,
                                                                      capsys):
    """600 nested lists parsed as JSON, then exhausted the stack in the decoder (load) or in
    `spacp info`'s printing: RecursionError and a traceback."""
    def edit(m, a):
        inner = 1
        for _ in range(600):
            inner = [inner]
        if where == "training":
            m["training"] = {"dict": {"deep": inner}}
        elif where == "parameter":
            m["model"]["params"]["random_state"] = inner
        else:
            node = {"class": "SuperpixelSegmenter", "params": {}, "state": {}}
            for _ in range(150):
                node = {"class": "SuperpixelSegmenter", "params": {"n_segments": {
                    "estimator": node}}, "state": {}}
            m["model"]["params"]["segmenter"] = {"estimator": node}

    path = tampered(model_file, tmp_path / "t.spacp", edit)
    message = "manifest.json nests more than 64 levels deep"
    with pytest.raises(ModelFileError, match=message):
        spacp.load(path)
    assert main(["info", str(path)]) == 2
    assert f"{path}: {message}" in capsys.readouterr().err


def test_convert_keeps_the_training_summary_and_may_rewrite_its_own_input(acp, tmp_path,
                                                                          capsys):
    """`spacp convert m.spacp m.spacp` dropped what `spacp fit` recorded of the training data."""
    training = {"source": "r/summer", "target": "r/winter", "pairs": 8}
    path = spacp.save(acp, tmp_path / "m.spacp", training=training)
    before = path.read_bytes()
    assert main(["convert", str(path), str(path)]) == 0
    assert path.read_bytes() == before
    assert read_manifest(path)["training"] == training
    assert main(["info", str(path)]) == 0
    assert "pairs=8" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ["m.spacp"]


def test_a_failed_write_names_the_model_file_and_keeps_the_old_one(acp, tmp_path, capsys,
                                                                   monkeypatch):
    """A full disk raised OSError without a file name, so the command line said only
    "error: No space left on device"; a read-only folder named spacp's temporary file."""
    import errno
    import tempfile

    path = spacp.save(spacp.TranslationDictionary(), tmp_path / "m.spacp")
    before = path.read_bytes()

    def full(zf, fh, manifest, arrays):
        fh.write(b"x" * 1000)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fmt, "_write_members", full)
    with pytest.raises(OSError, match="No space left") as exc:
        spacp.save(acp, path)
    assert exc.value.filename == str(path) and exc.value.errno == errno.ENOSPC
    assert main(["convert", str(path), str(path)]) == 2
    assert f"{path}: cannot write the model file (No space left on device)" in \
        capsys.readouterr().err
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["m.spacp"]
    monkeypatch.undo()

    def read_only(*args, dir=None, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied",
                              os.path.join(dir, ".spacp-tmp-abcdefgh-m.spacp.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    with pytest.raises(PermissionError) as exc:
        spacp.save(acp, tmp_path / "ro" / "m.spacp")
    assert exc.value.filename == str(tmp_path / "ro" / "m.spacp")


def test_memory_mapping_never_maps_index_arrays(tmp_path):
    """With mmap_mode="r" the dictionary's 1.5 MB of column indices stayed a view of the
    file: rewriting the file in place afterwards (cp onto it) changed indices that load had
    checked to lie in range, under scipy's compiled kernels. Index arrays are copies now;
    the counts (plain data) stay mapped."""
    n, nnz = 2000, 400_000
    rng = np.random.default_rng(0)
    rows = np.sort(rng.integers(0, n, nnz))
    cols = rng.integers(0, n, nnz)
    counts = sparse.csr_matrix((np.full(nnz, 2 ** 40, np.int64), (rows, cols)), shape=(n, n))
    counts.sum_duplicates()
    d = spacp.TranslationDictionary()
    d.n_source_words_ = d.n_target_words_ = n
    d.counts_ = counts
    d.source_fallback_ = d.target_fallback_ = np.full(n, -1, np.int64)
    d._cache = {}
    path = spacp.save(d, tmp_path / "d.spacp")
    loaded = spacp.load(path, mmap_mode="r").counts_
    assert loaded.indices.nbytes >= 1 << 20 and loaded.indices.dtype == np.int32
    assert loaded.indices.flags.writeable and loaded.indptr.flags.writeable  # copies
    assert not loaded.data.flags.writeable  # a read-only view of the mapped file
    assert (loaded != counts).nnz == 0


def test_trusted_pickles_that_are_not_spacp_models_are_refused_clearly(tmp_path):
    """With trust_pickle=True a payload without a model raised KeyError('model'), one with no
    spacp_version said "written by spacp None ... convert it with spacp None", and one whose
    model was 42 loaded as 42."""
    path = tmp_path / "old.spacp"
    cases = [({"format": "spacp-model", "spacp_version": spacp.__version__},
              "a pickle whose model is missing, not a spacp estimator"),
             ({"format": "spacp-model", "spacp_version": spacp.__version__, "model": 42},
              "a pickle whose model is a int, not a spacp estimator"),
             ({"format": "spacp-model", "model": spacp.TranslationDictionary()},
              "does not say which spacp wrote it")]
    for payload, message in cases:
        joblib.dump(payload, path)
        with pytest.raises(ModelFileError, match=message) as exc:
            spacp.load(path, trust_pickle=True)
        assert str(path) in str(exc.value)
        assert main(["convert", str(path), str(tmp_path / "new.spacp"), "--trust-pickle"]) == 2
    assert not (tmp_path / "new.spacp").exists()


def test_predict_refuses_an_unfitted_predictor_naming_the_file(tmp_path, capsys):
    """An unfitted AppearanceChangePredictor (a valid file) gave scikit-learn's "This
    AppearanceChangePredictor instance is not fitted yet", naming no file."""
    path = spacp.save(spacp.AppearanceChangePredictor(), tmp_path / "unfitted.spacp")
    assert main(["predict", str(path), str(tmp_path), str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{path} holds an AppearanceChangePredictor that was never fitted" in err
    assert "spacp fit" in err and not (tmp_path / "out").exists()


def test_a_descriptor_that_disagrees_with_the_vocabularies_is_refused_at_load(model_file,
                                                                              tmp_path):
    """descriptor_.color_bins=5 (144 numbers, the vocabularies' 159) loaded, and failed only
    at predict, naming no file."""
    def edit(m, a):
        m["model"]["state"]["descriptor_"]["estimator"]["params"]["color_bins"] = 5

    path = tampered(model_file, tmp_path / "t.spacp", edit)
    with pytest.raises(ModelFileError, match="descriptor_ describes a superpixel with 144 "
                       "numbers; the vocabularies were built from 159") as exc:
        spacp.load(path)
    assert str(path) in str(exc.value)
    assert len(spacp.load(model_file).descriptor_.get_feature_names_out()) == 159


def test_a_file_naming_a_cache_folder_is_refused(model_file, tmp_path, route):
    """memory="/some/folder" in a file loaded, and predict then wrote joblib's cache there:
    a file could make spacp write into any folder."""
    folder = tmp_path / "written-by-the-file"

    def edit(m, a):
        m["model"]["params"]["memory"] = str(folder)

    path = tampered(model_file, tmp_path / "t.spacp", edit)
    with pytest.raises(ModelFileError, match="names the cache folder memory=.*written-by-the-"
                       "file.*; a model file never names a folder to write into") as exc:
        spacp.load(path)
    assert str(path) in str(exc.value)
    assert not folder.exists()


def test_a_scalar_out_of_range_names_its_range(route, tmp_path):
    """An empty database said "it must lie in [1, None)"."""
    path = spacp.save(SeqSLAM(ds=3, match_window=1).fit(list(route["winter"])),
                      tmp_path / "seq.spacp")

    def edit(m, a):
        m["model"]["state"]["n_database_"] = 0
        _raw_member(m, a, "model.database_features_", (0, 2048))

    bad = tampered(path, tmp_path / "t.spacp", edit)
    with pytest.raises(ModelFileError, match=r"model.n_database_ is 0; it must lie in \[1, inf\)"):
        spacp.load(bad)
