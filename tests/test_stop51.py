"""Stop 51: holes found by adversarial use, closed (each test fails on the code before)."""
import io
import tracemalloc
import zipfile

import numpy as np
import pytest

from spacp.datasets.benchmarks import read_vpr_tutorial_ground_truth
from spacp.metrics import GroundTruth


def _reference(path):
    """The slow reference: numpy reads the members whole, the matrix form converts them."""
    with np.load(path) as data:
        hard = data["GThard"].T
        soft = data["GTsoft"].T if "GTsoft" in data.files else None
    return GroundTruth.from_matrix(hard, soft)


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("dtype", [bool, np.uint8, ">i2", np.float32])
def test_a_gt_npz_read_a_block_at_a_time_is_numpys_reading(tmp_path, monkeypatch, order,
                                                            dtype):
    """GThard and GTsoft are streamed in blocks (made tiny here, so a block ends mid-row);
    the ground truth is the one numpy's whole matrices give, in either memory order."""
    import spacp.datasets.benchmarks as benchmarks

    monkeypatch.setattr(benchmarks, "_GT_CHUNK", 7)
    rng = np.random.default_rng(0)
    hard = rng.random((23, 17)) < 0.2  # (database, query), VPR_Tutorial's orientation
    soft = hard | (rng.random((23, 17)) < 0.2)
    path = tmp_path / "GT.npz"
    np.savez_compressed(path, GThard=np.asarray(hard, dtype=dtype, order=order),
                        GTsoft=np.asarray(soft, dtype=dtype, order=order))
    got = read_vpr_tutorial_ground_truth(path, shape=(17, 23))
    assert got == _reference(path)
    assert got.shape == (17, 23) and got.n_hard == hard.sum()
    assert got.n_ignored == (soft & ~hard).sum()


def test_a_gt_npz_without_a_shape_is_read_in_memory_of_its_positives(tmp_path):
    """Without ``shape=`` a GThard's header is all that bounds it: a 400 MB matrix of
    booleans (0.4 MB compressed, ten positives) was decompressed whole, and numpy
    allocated all of it; now the matrix is read a block at a time."""
    hard = np.zeros((20_000, 20_000), bool)
    hard[np.arange(10), np.arange(10)] = True
    path = tmp_path / "GT.npz"
    np.savez_compressed(path, GThard=hard)
    del hard
    tracemalloc.start()
    try:
        gt = read_vpr_tutorial_ground_truth(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert gt.shape == (20_000, 20_000) and gt.n_hard == 10
    assert gt.positives(3).tolist() == [3]
    assert peak < 64 * 2**20, peak


def _npz_of(path, array_bytes, header):
    member = io.BytesIO()
    from numpy.lib import format as npy_format

    npy_format.write_array_header_1_0(member, header)
    member.write(array_bytes)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("GThard.npy", member.getvalue())


@pytest.mark.parametrize("values, dtype", [(b"\x00\x02\x01\x00", "|b1"),
                                           (np.array([0, np.nan, 1, 0]).tobytes(), "<f8")],
                         ids=["a bool byte of 2", "a NaN"])
def test_a_gt_npz_of_values_other_than_0_and_1_is_named(tmp_path, values, dtype):
    path = tmp_path / "GT.npz"
    _npz_of(path, values, {"descr": dtype, "fortran_order": False, "shape": (2, 2)})
    with pytest.raises(ValueError, match=r"GT\.npz: its GThard must hold booleans \(0 or 1\)"):
        read_vpr_tutorial_ground_truth(path)


@pytest.mark.parametrize("shape", [(4,), (0, 3), (2, 2, 1)])
def test_a_gt_npz_not_a_matrix_is_named_by_its_shape(tmp_path, shape):
    path = tmp_path / "GT.npz"
    np.savez(path, GThard=np.zeros(shape, bool))
    with pytest.raises(ValueError, match=r"GT\.npz: its GThard has shape .*expected a "
                                         r"non-empty 2-D \(database, query\) matrix"):
        read_vpr_tutorial_ground_truth(path)


def test_a_gt_npz_whose_soft_and_hard_differ_in_shape_is_named(tmp_path):
    path = tmp_path / "GT.npz"
    np.savez(path, GThard=np.eye(3, dtype=bool), GTsoft=np.eye(4, dtype=bool))
    with pytest.raises(ValueError, match=r"GT\.npz: its GTsoft has shape \(4, 4\) but its "
                                         r"GThard \(3, 3\)"):
        read_vpr_tutorial_ground_truth(path)
    np.savez(path, GTsoft=np.eye(4, dtype=bool))
    with pytest.raises(ValueError, match=r"GT\.npz has no GThard \(it holds GTsoft\)"):
        read_vpr_tutorial_ground_truth(path)
