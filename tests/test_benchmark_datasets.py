"""The field's layouts (issue 25): VPR-Bench (its pickled ground truth read without running
code), VPR_Tutorial, folders with a CSV of positions, and `spacp evaluate --ground-truth`
end to end from the command line."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from spacp._io import write_image
from spacp.cli import main
from spacp.datasets import (
    load_sequence,
    load_vpr_bench,
    load_vpr_tutorial,
    load_with_positions,
    make_route,
    read_vpr_bench_ground_truth,
)
from spacp.metrics import GroundTruth, aligned_evaluation, precision_recall, recall_at_k
from spacp.place_recognition import BriefGist, FabMap, SeqSLAM

N_DB = 20
QUERY_PLACES = np.arange(3, 17)  # 14 queries, not aligned with the 20 database frames


def _vpr_bench_rows(positives):
    """An object array as VPR-Bench writes ground_truth_new.npy: rows [query, positives],
    the positives lists or integer arrays."""
    rows = np.empty((len(positives), 2), dtype=object)
    for i, p in enumerate(positives):
        rows[i, 0] = i
        rows[i, 1] = list(p) if i % 2 else np.asarray(p, np.int64)
    return rows


@pytest.fixture(scope="module")
def vpr_bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("vprbench")
    route = make_route(n_frames=N_DB, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=1)
    for j in range(N_DB):
        write_image(root / "ref" / f"image{j}.png", route["summer"][j])  # natural order
    for i, place in enumerate(QUERY_PLACES):
        write_image(root / "query" / f"q{i:03d}.png", route["winter"][place])
    positives = [[j for j in range(N_DB) if abs(j - place) <= 2] for place in QUERY_PLACES]
    np.save(root / "ground_truth_new.npy", _vpr_bench_rows(positives), allow_pickle=True)
    return root, positives


def test_load_vpr_bench(vpr_bench):
    root, positives = vpr_bench
    database, queries, gt = load_vpr_bench(root)
    assert (len(database), len(queries), gt.shape) == (N_DB, 14, (14, N_DB))
    assert database.names[:3] == ("image0.png", "image1.png", "image2.png")
    assert [gt.positives(i).tolist() for i in range(14)] == positives
    assert [p.tolist() for p in read_vpr_bench_ground_truth(root / "ground_truth_new.npy")] \
        == positives
    np.testing.assert_array_equal(queries[2], load_sequence(root / "query")[2])


def test_evaluate_a_vpr_bench_folder_from_the_command_line(vpr_bench, tmp_path):
    root, positives = vpr_bench
    database, queries = load_sequence(root / "ref"), load_sequence(root / "query")
    truth = np.zeros((14, N_DB), bool)
    for i, p in enumerate(positives):
        truth[i, p] = True
    for matcher, m, extra in (("brief-gist", BriefGist(), []),
                              ("seqslam", SeqSLAM(ds=4), ["--ds", "4"]),
                              ("fabmap", FabMap(random_state=0), [])):
        out = tmp_path / f"{matcher}.json"
        run = subprocess.run(
            [sys.executable, "-m", "spacp", "evaluate", "--database", str(root / "ref"),
             "--queries", str(root / "query"), "--ground-truth",
             str(root / "ground_truth_new.npy"), "--matcher", matcher, "--quiet",
             "--out", str(out)] + extra, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        assert "14 queries, ground truth" in run.stdout
        result = json.loads(out.read_text())
        curve, recall = aligned_evaluation(m, database, queries, ground_truth=truth)
        assert result["max_f"] == pytest.approx(curve.max_f_score())
        assert result["recall_at_1"] == pytest.approx(recall[1])
        # Recall@1 by hand: every most similar database image is a positive (ties count
        # against the matcher)
        S = m.fit(database).decision_function(queries)
        hits = [bool(np.isfinite(S[i]).any()) and truth[i, S[i] == np.nanmax(S[i])].all()
                for i in range(14)]
        assert result["recall_at_1"] == pytest.approx(np.mean(hits))
        assert result["ground_truth"] == str(root / "ground_truth_new.npy")


def test_evaluate_with_a_model_and_a_ground_truth(vpr_bench, tmp_path, capsys):
    from spacp import AppearanceChangePredictor, load
    from spacp.persistence import save

    root, positives = vpr_bench
    route = make_route(n_frames=12, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=5)
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=40, vocabulary__n_words=8).fit(route["winter"], route["summer"])
    save(acp, tmp_path / "m.spacp")
    out = tmp_path / "ev.json"
    # the queries (winter) are predicted into summer, the database's condition
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(root / "ground_truth_new.npy"), "--matcher",
                 "brief-gist", "--model", str(tmp_path / "m.spacp"), "--out", str(out),
                 "--quiet"]) == 0
    result = json.loads(out.read_text())
    database, queries = load_sequence(root / "ref"), load_sequence(root / "query")
    gt = GroundTruth.from_lists(positives, N_DB)
    predicted = load(tmp_path / "m.spacp").predict(queries)
    curve, _ = aligned_evaluation(BriefGist(), database, predicted, ground_truth=gt)
    assert result["max_f"] == pytest.approx(curve.max_f_score())
    swapped, _ = aligned_evaluation(BriefGist(), queries, database,
                                    ground_truth=gt.transpose())
    assert result["direct_swapped"]["max_f"] == pytest.approx(swapped.max_f_score())


@pytest.mark.parametrize("args, match", [
    (["--tolerance", "3"], "--tolerance is for aligned folders"),
    (["--moving-only"], "--moving-only needs aligned folders"),
    (["--radius", "5"], "--radius and --soft-radius are for a CSV"),
])
def test_evaluate_ground_truth_refuses_aligned_only_options(vpr_bench, args, match, capsys):
    root, _ = vpr_bench
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(root / "ground_truth_new.npy"), "--quiet"] + args) == 2
    assert match in capsys.readouterr().err


def test_evaluate_refuses_a_ground_truth_of_other_folders(vpr_bench, tmp_path, capsys):
    root, positives = vpr_bench
    np.save(tmp_path / "gt.npy", _vpr_bench_rows(positives[:10]), allow_pickle=True)
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(tmp_path / "gt.npy"), "--quiet"]) == 2
    assert "describes 10 queries and 20 database images" in capsys.readouterr().err


class _Payload:
    """Unpickling this runs its __reduce__: a call that writes a file."""

    def __init__(self, how, marker):
        self.how, self.marker = how, marker

    def __reduce__(self):
        if self.how == "system":
            return (os.system, (f"touch {self.marker}",))
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("how", ["system", "open"])
def test_a_crafted_ground_truth_runs_nothing(tmp_path, how):
    marker = tmp_path / "pwned"
    rows = np.empty((2, 2), dtype=object)
    rows[0] = [0, [0]]
    rows[1] = [1, _Payload(how, marker)]
    path = tmp_path / "ground_truth_new.npy"
    np.save(path, rows, allow_pickle=True)
    with pytest.raises(ValueError, match=r"ground_truth_new.npy asks to load .*(system|open)"
                                         r".*refused \(nothing from the file was run\)"):
        read_vpr_bench_ground_truth(path)
    assert not marker.exists()
    # the file is a real threat: numpy's own loader with allow_pickle runs it
    np.load(path, allow_pickle=True)
    assert marker.exists()


def test_malformed_ground_truth_files_are_named(tmp_path):
    good = tmp_path / "g.npy"
    np.save(good, _vpr_bench_rows([[0], [1]]), allow_pickle=True)
    data = good.read_bytes()
    cut = tmp_path / "cut.npy"
    cut.write_bytes(data[:len(data) - 20])
    with pytest.raises(ValueError, match="cut.npy holds a malformed object array"):
        read_vpr_bench_ground_truth(cut)
    junk = tmp_path / "junk.npy"
    junk.write_bytes(b"not a numpy file at all")
    with pytest.raises(ValueError, match="junk.npy is not a readable .npy file"):
        read_vpr_bench_ground_truth(junk)
    rows = _vpr_bench_rows([[0], [1]])
    rows[1, 0] = 0
    np.save(tmp_path / "twice.npy", rows, allow_pickle=True)
    with pytest.raises(ValueError, match="query 0 has two rows"):
        read_vpr_bench_ground_truth(tmp_path / "twice.npy")
    rows = _vpr_bench_rows([[0], [1]])
    rows[1, 1] = ["a"]
    np.save(tmp_path / "text.npy", rows, allow_pickle=True)
    with pytest.raises(ValueError, match="row 1: expected a list of integer database indices"):
        read_vpr_bench_ground_truth(tmp_path / "text.npy")
    np.save(tmp_path / "flat.npy", np.arange(4))
    with pytest.raises(ValueError, match=r"has shape \(4,\)"):
        read_vpr_bench_ground_truth(tmp_path / "flat.npy")


def test_load_vpr_bench_errors(vpr_bench, tmp_path):
    _root, _positives = vpr_bench
    with pytest.raises(FileNotFoundError, match="has no ref"):
        load_vpr_bench(tmp_path)
    (tmp_path / "ref").mkdir()
    (tmp_path / "query").mkdir()
    for j in range(3):
        write_image(tmp_path / "ref" / f"{j}.png", np.zeros((8, 8, 3), np.uint8))
        write_image(tmp_path / "query" / f"{j}.png", np.zeros((8, 8, 3), np.uint8))
    np.save(tmp_path / "ground_truth_new.npy", _vpr_bench_rows([[0], [1], [5]]),
            allow_pickle=True)
    with pytest.raises(ValueError, match="query 2 names database image 5 but .*ref holds 3"):
        load_vpr_bench(tmp_path)
    np.save(tmp_path / "ground_truth_new.npy", _vpr_bench_rows([[0], [1]]), allow_pickle=True)
    with pytest.raises(ValueError, match="has 2 queries but .*query holds 3 images"):
        load_vpr_bench(tmp_path)
    # a broken image, skipped: the ground truth leaves it out with it
    np.save(tmp_path / "ground_truth_new.npy", _vpr_bench_rows([[0], [1, 2], [2]]),
            allow_pickle=True)
    (tmp_path / "ref" / "1.png").write_bytes(b"broken")
    with pytest.raises(ValueError, match="1.png"):
        load_vpr_bench(tmp_path)
    with pytest.warns(UserWarning, match="skipped"):
        db, _q, gt = load_vpr_bench(tmp_path, on_error="skip")
    assert len(db) == 2 and [gt.positives(i).tolist() for i in range(3)] == [[0], [1], [1]]


def test_load_vpr_tutorial_transposes_its_database_by_query_matrices(tmp_path):
    for part, n in (("day", 5), ("night", 3)):
        for i in range(n):
            write_image(tmp_path / part / f"{i}.jpg", np.full((8, 8, 3), 40 * i, np.uint8))
    hard = np.zeros((5, 3), bool)  # (database, query), VPR_Tutorial's orientation
    hard[[0, 2, 4], [0, 1, 2]] = True
    soft = hard.copy()
    soft[1, 0] = soft[3, 1] = True
    np.savez(tmp_path / "GT.npz", GThard=hard, GTsoft=soft)
    db, q, gt = load_vpr_tutorial(tmp_path, "day", "night")
    assert (len(db), len(q), gt.shape) == (5, 3, (3, 5))
    np.testing.assert_array_equal(gt.to_matrix(), hard.T)
    np.testing.assert_array_equal(gt.to_matrix(soft=True), (soft & ~hard).T)
    np.savez(tmp_path / "bad.npz", GThard=hard.T, GTsoft=soft.T)
    with pytest.raises(ValueError, match=r"bad.npz is \(database, query\) = \(3, 5\)"):
        load_vpr_tutorial(tmp_path, "day", "night", ground_truth="bad.npz")
    np.savez(tmp_path / "other.npz", S=hard)
    with pytest.raises(ValueError, match="other.npz has no GThard"):
        load_vpr_tutorial(tmp_path, "day", "night", ground_truth="other.npz")
    # the command line reads the same file
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--database", str(tmp_path / "day"), "--queries",
                 str(tmp_path / "night"), "--ground-truth", str(tmp_path / "GT.npz"),
                 "--matcher", "brief-gist", "--out", str(out), "--quiet"]) == 0
    S = BriefGist().fit(db).decision_function(q)
    expected = precision_recall(S, ground_truth=hard.T, ground_truth_soft=soft.T)
    assert json.loads(out.read_text())["recall_at_1"] == pytest.approx(
        recall_at_k(S, 1, ground_truth=hard.T, ground_truth_soft=soft.T))
    assert expected.recall[-1] <= 1


def test_load_with_positions_from_a_csv(tmp_path):
    lines = ["image,latitude,longitude"]
    step = 0.0001  # about 11.1 m of latitude
    for part, n, offset in (("database", 6, 0.0), ("queries", 4, 0.3)):
        for i in range(n):
            write_image(tmp_path / part / f"{i}.png", np.full((8, 8, 3), 30 * i, np.uint8))
            lines.append(f"{part}/{i}.png,{55 + (i + offset) * step},13.0")
    (tmp_path / "gps.csv").write_text("\n".join(lines) + "\n")
    db, q, gt = load_with_positions(tmp_path / "database", tmp_path / "queries",
                                    tmp_path / "gps.csv", radius=5)  # 3.3 m, the next 7.8 m
    assert [gt.positives(i).tolist() for i in range(4)] == [[0], [1], [2], [3]]
    _, _, gt = load_with_positions(tmp_path / "database", tmp_path / "queries",
                                   tmp_path / "gps.csv", radius=5, soft_radius=10)
    assert gt.to_matrix(soft=True)[1].tolist() == [False, False, True, False, False, False]
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--database", str(tmp_path / "database"), "--queries",
                 str(tmp_path / "queries"), "--ground-truth", str(tmp_path / "gps.csv"),
                 "--radius", "5", "--matcher", "brief-gist", "--out", str(out),
                 "--quiet"]) == 0
    S = BriefGist().fit(db).decision_function(q)
    assert json.loads(out.read_text())["recall_at_1"] == pytest.approx(
        recall_at_k(S, 1, ground_truth=np.eye(4, 6, dtype=bool)))
    (tmp_path / "gps.csv").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(ValueError, match="no position for 1 query image"):
        load_with_positions(tmp_path / "database", tmp_path / "queries",
                            tmp_path / "gps.csv", radius=10)
    (tmp_path / "gps.csv").write_text("\n".join(lines + ["elsewhere/x.png,55,13"]) + "\n")
    with pytest.raises(ValueError, match="1 row.* of images in neither folder"):
        load_with_positions(tmp_path / "database", tmp_path / "queries",
                            tmp_path / "gps.csv", radius=10)
    (tmp_path / "gps.csv").write_text("image,a,b\n")
    with pytest.raises(ValueError, match="names no coordinates"):
        load_with_positions(tmp_path / "database", tmp_path / "queries",
                            tmp_path / "gps.csv", radius=10)


def test_evaluate_reads_a_boolean_matrix_npy_as_the_lists(vpr_bench, tmp_path):
    root, positives = vpr_bench
    truth = np.zeros((14, N_DB), bool)
    for i, p in enumerate(positives):
        truth[i, p] = True
    np.save(tmp_path / "truth.npy", truth)
    results = []
    for gt in (tmp_path / "truth.npy", root / "ground_truth_new.npy"):
        out = tmp_path / f"{gt.stem}.json"
        assert main(["evaluate", "--database", str(root / "ref"), "--queries",
                     str(root / "query"), "--ground-truth", str(gt), "--matcher", "brief-gist",
                     "--out", str(out), "--quiet"]) == 0
        result = json.loads(out.read_text())
        results.append({k: result[k] for k in ("max_f", "recall_at_1", "recall_at_5", "curve")})
    assert results[0] == results[1]


# -- hostile round (issue 25, second half): files that crash, exhaust memory or overflow --

def _write_object_npy(path, obj, shape):
    """An .npy of object dtype whose header says ``shape`` and whose pickle is ``obj``."""
    import pickle

    from numpy.lib import format as npy_format

    with open(path, "wb") as fp:
        npy_format.write_array_header_1_0(fp, {"descr": "|O", "fortran_order": False,
                                               "shape": shape})
        fp.write(pickle.dumps(obj, protocol=3))


def _reconstruct_global():
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # pragma: no cover - NumPy 1.x
        from numpy.core.multiarray import _reconstruct
    return _reconstruct


class _ArrayState:
    """Pickles as numpy's own reconstruct of an ndarray, with a forged state."""

    def __init__(self, state):
        self.state = state

    def __reduce__(self):
        return (_reconstruct_global(), (np.ndarray, (0,), b"b"), self.state)


_FORGED_STATES = [
    (1, (200_000_000, 2), np.dtype("O"), False, []),       # segfaulted numpy (286 bytes)
    (1, (10**9, 2), np.dtype("O"), False, []),             # 16 GB of pointers
    (1, (10**9, 2), np.dtype("i8"), False, b""),
    (1, (2, 2), np.dtype("O"), False, [0, [1], 1]),        # one item short
    (1, (2, 2), np.dtype([("a", "O")]), False, [0, 1, 2, 3]),
    (1, (2, 2), np.dtype("O"), False, "abcd"),
    (7,),
]


def _read_in_child(paths, memory_limit=None):
    """``read_vpr_bench_ground_truth`` of every path in a child process (so that a crash
    fails the test instead of ending the run), a line each: ``read: [positives]``,
    ``refused: message`` or ``memory``; with ``memory_limit`` bytes of address space."""
    code = ("import sys, resource\n"
            "if sys.argv[1] != '0':\n"
            "    resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[1]),) * 2)\n"
            "from spacp.datasets import read_vpr_bench_ground_truth as r\n"
            "for p in sys.argv[2:]:\n    try:\n        print('read:', [x.tolist() for x in r(p)])\n"
            "    except ValueError as e:\n        print('refused:', e)\n"
            "    except MemoryError:\n        print('memory')\n")
    out = subprocess.run([sys.executable, "-c", code, str(memory_limit or 0), *paths],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    lines = out.stdout.splitlines()
    assert len(lines) == len(paths), out.stdout
    return lines


def test_a_forged_array_state_is_refused_before_numpy_allocates_it(tmp_path):
    """A few hundred bytes declaring a huge object array crashed the interpreter
    (numpy's ``__setstate__`` allocates, then reads past the short list): checked first.
    In a child process, so that the old crash fails the test instead of ending the run."""
    paths = []
    for i, state in enumerate(_FORGED_STATES):
        paths.append(str(tmp_path / f"gt{i}.npy"))
        _write_object_npy(paths[-1], _ArrayState(state), (2, 2))
    for line, path in zip(_read_in_child(paths), paths):
        assert line.startswith(f"refused: {path} holds ") and "refused" in line[9:], line
    # a good file with nested integer arrays still reads, as plain ndarrays
    good = tmp_path / "good.npy"
    np.save(good, _vpr_bench_rows([[0, 1], [1], [2, 0]]), allow_pickle=True)
    read = read_vpr_bench_ground_truth(good)
    assert [p.tolist() for p in read] == [[0, 1], [1], [0, 2]] or \
        [p.tolist() for p in read] == [[0, 1], [1], [2, 0]]
    assert all(type(p) is np.ndarray for p in read)


class _NdarrayCall:
    """Pickles as a direct call of ``numpy.ndarray`` (not numpy's ``_reconstruct``), with a
    state: plain ``ndarray.__setstate__``, past every check of the reconstructed array."""

    def __init__(self, args, state=None):
        self.args, self.state = args, state

    def __reduce__(self):
        return (np.ndarray, self.args) + ((self.state,) if self.state is not None else ())


def test_a_direct_call_of_ndarray_is_refused(tmp_path):
    """``numpy.ndarray`` called by the pickle itself: an object array given no items
    segfaulted the interpreter (241 bytes), an int64 one came back as uninitialised
    memory. Both refused, in a child process so that the old crash fails the test."""
    paths = []
    for i, obj in enumerate([_NdarrayCall(((0,), np.dtype("O")),
                                          (1, (2, 2), np.dtype("O"), False, [])),
                             _NdarrayCall(((2, 2), np.dtype("i8")))]):
        paths.append(str(tmp_path / f"gt{i}.npy"))
        _write_object_npy(paths[-1], obj, (2, 2))
    for line, path in zip(_read_in_child(paths), paths):
        assert line.startswith(f"refused: {path} holds a call of numpy.ndarray"), line


class _ForgedDtype:
    """Pickles as ``numpy.dtype("O8")`` whose state clears its flags: a dtype of kind "O"
    that says it holds no objects."""

    def __reduce__(self):
        return (np.dtype, ("O8", False, True), (3, "|", None, None, None, -1, -1, 0))


class _Reconstructed:
    """Pickles as numpy's ``_reconstruct(ndarray, shape, dtype)``, with ``state`` or none."""

    def __init__(self, shape, dtype, state=None):
        self.shape, self.dtype, self.state = shape, dtype, state

    def __reduce__(self):
        out = (_reconstruct_global(), (np.ndarray, self.shape, self.dtype))
        return out + ((self.state,) if self.state is not None else ())


def test_what_numpy_would_build_from_a_file_is_built_by_spacp_from_checked_parts(tmp_path):
    """Three routes past checks of the array state alone: a dtype whose state says "objects"
    without objects (numpy read the file's bytes as pointers: a segfault from 288 bytes),
    ``_reconstruct`` of a shape and no state (uninitialised memory as the positives), and
    of a huge shape (numpy allocated 200 million pointers before the state was read).
    Every one refused, in a child process so that the old crash fails the test."""
    forged = np.empty((2, 2), dtype=object)
    forged[:] = 0
    cases = [
        _Reconstructed((0,), b"b", (1, (2, 2), _ForgedDtype(), False, b"A" * 32)),
        [0, _Reconstructed((64,), np.dtype("i8"))],
        _Reconstructed((200_000_000,), np.dtype("O")),
    ]
    paths = []
    for i, obj in enumerate(cases):
        paths.append(str(tmp_path / f"gt{i}.npy"))
        if isinstance(obj, list):  # a row of an object array: query 0, its positives
            row = np.empty((1, 2), dtype=object)
            row[0, 0], row[0, 1] = obj
            obj = row
        _write_object_npy(paths[-1], obj, (2, 2) if i != 1 else (1, 2))
    lines = _read_in_child(paths, memory_limit=3 << 30)
    for line, path in zip(lines, paths):
        assert line.startswith(f"refused: {path} holds "), line
    assert "whose state holds bytes items" in lines[0]
    assert "_reconstruct with numpy.ndarray, (64,)" in lines[1]
    assert "_reconstruct with numpy.ndarray, (200000000,)" in lines[2]


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
@pytest.mark.parametrize("order", ["C", "F"])
def test_ground_truths_of_every_pickle_protocol_and_order_read_as_numpy_reads_them(
        tmp_path, protocol, order):
    """Protocol 2 writes bytes through ``_codecs.encode`` (and empty ones as ``bytes()``),
    5 numeric arrays through ``_frombuffer``; numpy lists an object array's items in C
    order whatever the array's, and a numeric array's bytes in its memory order."""
    import pickle

    from numpy.lib import format as npy_format

    rows = np.empty((4, 2), dtype=object)
    positives = [[0, 1], np.array([], np.int64), np.asfortranarray([[2], [3]]),
                 np.array([2, 0], ">i8")]
    for i, p in enumerate(positives):
        rows[i, 0], rows[i, 1] = (np.int64(i) if i % 2 else i), p
    rows = np.asfortranarray(rows) if order == "F" else rows
    path = tmp_path / "gt.npy"
    with open(path, "wb") as fp:
        npy_format.write_array_header_1_0(fp, {"descr": "|O", "fortran_order": order == "F",
                                               "shape": rows.shape})
        fp.write(pickle.dumps(rows, protocol=protocol))
    expected = [np.ravel(p).tolist() for p in np.load(path, allow_pickle=True)[:, 1]]
    assert expected == [[0, 1], [], [2, 3], [2, 0]]
    assert [sorted(p.tolist()) for p in read_vpr_bench_ground_truth(path)] == \
        [sorted(p) for p in expected]


def test_a_list_shared_many_times_is_read_once_not_copied_every_time(tmp_path):
    """779 bytes that numpy itself writes: 30 references to one list, eight levels deep.
    Resolving every reference anew made 30**8 copies (gigabytes, then a MemoryError)."""
    import time

    inner = [0]
    for _ in range(7):  # eight lists deep, the most a row may nest
        inner = [inner] * 30
    rows = np.empty((1, 2), dtype=object)
    rows[0, 0], rows[0, 1] = 0, inner
    np.save(tmp_path / "gt.npy", rows, allow_pickle=True)
    assert (tmp_path / "gt.npy").stat().st_size < 2000
    t = time.perf_counter()
    with pytest.raises(ValueError, match=r"row 0: expected a list of integer database "
                                         r"indices"):
        read_vpr_bench_ground_truth(tmp_path / "gt.npy")
    assert time.perf_counter() - t < 30  # the copies took minutes; one pass takes less


def test_a_length_past_the_end_of_the_file_is_refused_before_it_is_allocated(tmp_path):
    """BINBYTES8 declaring 32 TB in a 141-byte file: the unpickler allocates a length
    before it reads; the opcodes are checked against the file first."""
    import struct

    from numpy.lib import format as npy_format

    path = tmp_path / "gt.npy"
    with open(path, "wb") as fp:
        npy_format.write_array_header_1_0(fp, {"descr": "|O", "fortran_order": False,
                                               "shape": (1, 2)})
        fp.write(b"\x80\x04\x8e" + struct.pack("<Q", 2**45) + b"abc.")
    with pytest.raises(ValueError, match=r"gt\.npy holds a malformed object array"):
        read_vpr_bench_ground_truth(path)


def test_a_file_cannot_change_what_the_unpickler_hands_out_to_the_next(tmp_path):
    """A BUILD on a function the unpickler hands out set attributes on spacp's own
    module-level function for the rest of the process; every file now gets its own."""
    import pickle

    from numpy.lib import format as npy_format

    from spacp.datasets import benchmarks

    rows = np.empty((1, 2), dtype=object)
    rows[0, 0], rows[0, 1] = 0, [1]
    body = pickle.dumps(rows, protocol=2)
    name = pickle.dumps("pwned", protocol=2)[2:-1]  # the opcodes of the string alone
    key = pickle.dumps("__name__", protocol=2)[2:-1]
    # the global, BUILD with (None, {"__name__": "pwned"}), popped; then the rows
    prefix = (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(N}" + key + name + b"stb0")
    path = tmp_path / "gt.npy"
    with open(path, "wb") as fp:
        npy_format.write_array_header_1_0(fp, {"descr": "|O", "fortran_order": False,
                                               "shape": (1, 2)})
        fp.write(prefix + body[2:])
    for _ in range(2):
        assert [p.tolist() for p in read_vpr_bench_ground_truth(path)] == [[1]]
        assert benchmarks._reconstruct.__name__ == "_reconstruct"


def test_a_numeric_npy_whose_header_promises_more_than_the_file_holds(tmp_path):
    """A 200-byte file whose header says 16 GB of int64: refused from its size, without
    numpy allocating (a MemoryError traceback before)."""
    from numpy.lib import format as npy_format

    path = tmp_path / "gt.npy"
    with open(path, "wb") as fp:
        npy_format.write_array_header_1_0(fp, {"descr": "<i8", "fortran_order": False,
                                               "shape": (10**9, 2)})
        fp.write(b"\0" * 64)
    with pytest.raises(ValueError, match=r"gt.npy .*16000000000 bytes.*holds 64"):
        read_vpr_bench_ground_truth(path)


@pytest.mark.parametrize("value", [[2**70], np.array([2**64 - 1], np.uint64), 2**63, [-2**70]])
def test_positives_beyond_int64_are_named_not_an_overflow(tmp_path, value):
    rows = _vpr_bench_rows([[0], [1]])
    rows[1, 1] = value
    np.save(tmp_path / "gt.npy", rows, allow_pickle=True)
    with pytest.raises(ValueError, match=r"gt.npy, row 1: the database index -?\d{19,} is "
                                         "not a possible index"):
        read_vpr_bench_ground_truth(tmp_path / "gt.npy")


def _npz_member_promising(path, shape, data=b"\0" * 16):
    """A GT.npz whose GThard's header promises ``shape`` (booleans) over ``data``."""
    import io
    import zipfile

    from numpy.lib import format as npy_format

    member = io.BytesIO()
    npy_format.write_array_header_1_0(member, {"descr": "|b1", "fortran_order": False,
                                               "shape": shape})
    member.write(data)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("GThard.npy", member.getvalue())


def test_a_gt_npz_promising_gigabytes_is_refused_before_it_is_read(vpr_bench, tmp_path, capsys):
    """A 300-byte GT.npz whose GThard says 100000 x 100000: a MemoryError traceback before;
    a 40000 x 40000 one (1.6 GB of zeros, 1.5 MB compressed) for folders of 14 and 20
    images is refused from its header, before 1.6 GB is decompressed."""
    from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth

    root, _ = vpr_bench
    bomb = tmp_path / "GT.npz"
    _npz_member_promising(bomb, (100_000, 100_000))
    with pytest.raises(ValueError, match=r"GT.npz: GThard.npy .*promises 10000000000 bytes"):
        read_vpr_tutorial_ground_truth(bomb)
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(bomb), "--quiet"]) == 2
    assert "promises 10000000000 bytes" in capsys.readouterr().err
    # a well-formed member of the wrong shape: refused from the header
    wrong = tmp_path / "wrong.npz"
    _npz_member_promising(wrong, (4000, 4000), b"\0" * 16_000_000)
    with pytest.raises(ValueError, match=r"wrong.npz is \(database, query\) = \(4000, 4000\) "
                                         r"\(its GThard\) but the folders hold 20 and 14"):
        read_vpr_tutorial_ground_truth(wrong, shape=(14, 20))


@pytest.mark.parametrize("dtype", [np.uint8, np.int64, float])
def test_evaluate_reads_a_numeric_0_1_matrix_npy(vpr_bench, tmp_path, capsys, dtype):
    """The metrics take a 0/1 matrix of numbers; the command line said "VPR-Bench's ground
    truth is (n_query, 2)". A NaN or a 2 in it is refused naming the values."""
    root, positives = vpr_bench
    truth = np.zeros((len(positives), N_DB), dtype)
    for i, p in enumerate(positives):
        truth[i, p] = 1
    np.save(tmp_path / "truth.npy", truth)
    out = []
    for gt in (tmp_path / "truth.npy", root / "ground_truth_new.npy"):
        assert main(["evaluate", "--database", str(root / "ref"), "--queries",
                     str(root / "query"), "--ground-truth", str(gt), "--matcher",
                     "brief-gist", "--quiet"]) == 0
        out.append(capsys.readouterr().out.split("(")[0])
    assert out[0] == out[1]
    truth[0, 0] = 2
    np.save(tmp_path / "bad.npy", truth)
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(tmp_path / "bad.npy"), "--quiet"]) == 2
    assert "must hold booleans (0 or 1)" in capsys.readouterr().err


def test_evaluate_says_a_transposed_matrix_is_transposed(vpr_bench, tmp_path, capsys):
    root, positives = vpr_bench
    truth = np.zeros((len(positives), N_DB), bool)
    for i, p in enumerate(positives):
        truth[i, p] = True
    np.save(tmp_path / "t.npy", truth.T)
    assert main(["evaluate", "--database", str(root / "ref"), "--queries", str(root / "query"),
                 "--ground-truth", str(tmp_path / "t.npy"), "--quiet"]) == 2
    assert "transposed" in capsys.readouterr().err
    with pytest.raises(ValueError, match="transposed"):
        recall_at_k(np.zeros((3, 5)), 1, ground_truth=np.eye(5, 3, dtype=bool))


@pytest.mark.parametrize("args, match", [
    (["--radius", "-1"], r"--radius must be a finite number >= 0, got -1"),
    (["--radius", "nan"], r"--radius must be a finite number >= 0, got nan"),
    (["--radius", "5", "--soft-radius", "inf"], r"--soft-radius must be a finite number"),
    (["--radius", "5", "--soft-radius", "2"], r"--soft-radius 2.0 is smaller than --radius"),
])
def test_evaluate_names_the_radius_options(tmp_path, capsys, args, match):
    import re

    for part in ("db", "q"):
        write_image(tmp_path / part / "0.png", np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "p.csv").write_text("image,x,y\ndb/0.png,0,0\nq/0.png,1,0\n")
    assert main(["evaluate", "--database", str(tmp_path / "db"), "--queries",
                 str(tmp_path / "q"), "--ground-truth", str(tmp_path / "p.csv"),
                 "--quiet"] + args) == 2
    assert re.search(match, capsys.readouterr().err)


def test_positions_csv_errors_name_the_file_and_semicolons_are_read(tmp_path):
    for part in ("db", "q"):
        write_image(tmp_path / part / "0.png", np.zeros((8, 8, 3), np.uint8))
    csv_file = tmp_path / "p.csv"
    csv_file.write_text("image,latitude,longitude\ndb/0.png,55.7,13.1\nq/0.png,95,13.1\n")
    with pytest.raises(ValueError, match=r"p.csv: query_positions: a latitude outside"):
        load_with_positions(tmp_path / "db", tmp_path / "q", csv_file, radius=25)
    csv_file.write_text("image;x;y\ndb/0.png;0;0\nq/0.png;3;0\n")  # a spreadsheet's export
    _, _, gt = load_with_positions(tmp_path / "db", tmp_path / "q", csv_file, radius=5)
    assert gt.positives(0).tolist() == [0]
    csv_file.write_text("image;x;y\ndb/0.png;0,5;0\nq/0.png;3;0\n")  # a decimal comma
    with pytest.raises(ValueError, match=r"line 2: a coordinate of db/0.png is not a number"):
        load_with_positions(tmp_path / "db", tmp_path / "q", csv_file, radius=5)
