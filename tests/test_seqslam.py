import numpy as np
import pytest

from spacp.metrics import precision_recall
from spacp.place_recognition import SeqSLAM
from spacp.place_recognition.seqslam import velocity_offsets


# ------------------------------------------------ an independent, slow OpenSeqSLAM (section 1.2)
def _slow_seqslam(ref, qry, ds=10, vmin=0.8, vmax=1.2, R=10, Rwin=10):
    """ref, qry: lists of already preprocessed uint8 thumbnails."""
    n_ref, n_q = len(ref), len(qry)
    D = np.zeros((n_ref, n_q))
    for i in range(n_ref):
        for j in range(n_q):
            D[i, j] = np.abs(ref[i].astype(float) - qry[j]).sum() / n_ref
    DD = np.zeros_like(D)
    for j in range(n_q):
        for i in range(n_ref):
            a, b = max(0, i - R // 2), min(n_ref - 1, i + R // 2)
            w = D[a:b + 1, j]
            mean = sum(w) / len(w)
            std = np.sqrt(sum((x - mean) ** 2 for x in w) / (len(w) - 1))
            DD[i, j] = (D[i, j] - mean) / std if std > 0 else np.nan
    DD = DD - np.nanmin(DD)
    ds += ds % 2
    h = ds // 2
    moves = []
    m = vmin * ds
    while m <= vmax * ds + 1e-10:
        moves.append(m)
        m += 1
    vs = [mv / ds for mv in moves]
    matches = {}
    for N in range(h, n_q - h):
        score = []
        for s in range(n_ref):
            best = np.inf
            for v in vs:
                total = 0.0
                for t in range(ds + 1):
                    r = min(s + int(np.floor(t * v)), n_ref)
                    x = np.inf if r == n_ref else DD[r, N - h + t]
                    total += np.inf if np.isnan(x) else x
                best = min(best, total)
            score.append(best)
        score = np.array(score)
        s_best = int(np.argmin(score))
        lo, hi = max(0, s_best - Rwin // 2), min(n_ref - 1, s_best + Rwin // 2)
        rest = [score[s] for s in range(n_ref) if s < lo or s > hi]
        second = min(rest) if rest else np.inf
        matches[N] = (s_best + h, 0.0 if np.isinf(second) else score[s_best] / second)
    return matches


def _compare(ref, qry, **kw):
    m = SeqSLAM(**kw)
    m.fit(ref)
    got = m.predict(qry)
    feats_r, feats_q = m.transform(ref), m.transform(qry)
    shape = tuple(kw.get("image_size", (32, 64)))
    slow = _slow_seqslam([f.reshape(shape) for f in feats_r], [f.reshape(shape) for f in feats_q],
                         ds=kw.get("ds", 10), R=kw.get("contrast_window", 10),
                         Rwin=kw.get("match_window", 10))
    for N in range(len(qry)):
        if N in slow:
            assert got.index[N] == slow[N][0], N
            assert abs(-got.score[N] - slow[N][1]) < 1e-9, N
        else:
            assert got.index[N] == -1 and np.isnan(got.score[N])


@pytest.mark.parametrize("ds", [4, 5, 10])
def test_equals_slow_reference_on_random_thumbnails(ds):
    rng = np.random.default_rng(ds)
    base = rng.integers(0, 256, (36, 16, 24)).astype(np.uint8)
    ref = list(base)
    qry = list(np.clip(base + rng.normal(0, 40, base.shape), 0, 255).astype(np.uint8))
    _compare(ref, qry, image_size=(16, 24), ds=ds)


def test_equals_slow_reference_with_flat_windows():
    """Identical consecutive frames (a stationary train) give 0/0 in the enhancement."""
    rng = np.random.default_rng(9)
    frames = rng.integers(0, 256, (24, 16, 16)).astype(np.uint8)
    frames[5:12] = frames[5]  # seven identical frames
    frames[0] = 77  # flat: patch normalisation gives 0
    _compare(list(frames), list(frames[::-1]), image_size=(16, 16), ds=4)


def test_equals_slow_reference_on_real_frames(nordland_small):
    ref = list(nordland_small["summer"][300:340])
    qry = list(nordland_small["winter"][300:340])
    _compare(ref, qry, ds=6)


@pytest.mark.parametrize("ds, velocities", [
    (4, [0.8, 1.05]),
    (6, [0.8, 0.9667, 1.1333]),
    (10, [0.8, 0.9, 1.0, 1.1, 1.2]),
    (20, list(np.round(np.arange(0.8, 1.2001, 0.05), 4))),
])
def test_velocity_sets(ds, velocities):
    got_ds, v, offs = velocity_offsets(ds)
    assert got_ds == ds
    np.testing.assert_allclose(v, velocities, atol=1e-4)
    assert offs.shape == (len(velocities), ds + 1)
    np.testing.assert_array_equal(offs[:, 0], 0)


def test_odd_ds_raised_to_even():
    assert velocity_offsets(3)[0] == 4 and velocity_offsets(5)[0] == 6
    rng = np.random.default_rng(0)
    frames = list(rng.integers(0, 256, (30, 32, 64)).astype(np.uint8))
    a = SeqSLAM(ds=5).fit(frames).predict(frames)
    b = SeqSLAM(ds=6).fit(frames).predict(frames)
    np.testing.assert_array_equal(a.index, b.index)
    assert (a.index[:3] == -1).all() and (a.index[-3:] == -1).all()


def test_matrices_and_similarity(nordland_small):
    ref = list(nordland_small["summer"][:60])
    qry = list(nordland_small["winter"][:60])
    m = SeqSLAM(ds=4).fit(ref)
    D = m.difference_matrix(qry)
    DD = m.enhanced_matrix(qry)
    assert D.shape == DD.shape == (60, 60) and np.nanmin(DD) == 0
    t = m.transform(qry)
    assert t.shape == (60, 32 * 64) and t.dtype == np.uint8
    S = m.decision_function(qry)
    assert S.shape == (60, 60)
    matches = m.predict(qry)
    ok = matches.index >= 0
    assert ok.sum() == 56


def test_sequence_matching_beats_single_frames_on_real_data(nordland_small):
    ref = list(nordland_small["summer"][:400])
    qry = list(nordland_small["winter"][:400])
    f = {}
    for ds in (4, 10):
        m = SeqSLAM(ds=ds).fit(ref).predict(qry)
        f[ds] = precision_recall(m.score, m.index, database_places=np.arange(400)).max_f_score()
    assert f[10] > f[4] > 0.3


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_difference_matrix_is_sad_for_any_block_shape(n_jobs):
    """Sizes that the kernel's 4 x 4 blocks and 32-query runs do not divide, in threads."""
    rng = np.random.default_rng(3)
    ref = list(rng.integers(0, 256, (37, 16, 24)).astype(np.uint8))
    qry = list(rng.integers(0, 256, (70, 16, 24)).astype(np.uint8))
    m = SeqSLAM(image_size=(16, 24), ds=4, n_jobs=n_jobs).fit(ref)
    R, Q = m.transform(ref).astype(float), m.transform(qry).astype(float)
    sad = np.abs(R[:, None, :] - Q[None, :, :]).sum(-1)
    np.testing.assert_array_equal(m._difference(m.transform(qry), scale=1.0), sad)
    np.testing.assert_allclose(m.difference_matrix(qry), sad / len(R), rtol=1e-15)
    serial = SeqSLAM(image_size=(16, 24), ds=4, n_jobs=1).fit(ref)
    np.testing.assert_array_equal(m.enhanced_matrix(qry), serial.enhanced_matrix(qry))
    a, b = m.predict(qry), serial.predict(qry)
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_array_equal(a.score, b.score)


@pytest.mark.parametrize("shape", [(180, 200), (200, 400)])
def test_large_thumbnails_keep_the_sums_exact(shape):
    """Thumbnails past float32's exact integers: 36,000 pixels (a database row's sum plus
    a query's can pass 2**24, so the kernel sums runs of pixels) and 80,000 (a sum of
    absolute differences itself can pass it, so the matrices are float64; the row sums
    here do pass it, and one float32 sum of every pixel was off by up to 1). The
    differences equal a float64 reference's exactly, the streamed search the whole one's
    bit for bit, and the matches an independent slow reference's."""
    from sklearn import config_context

    rng = np.random.default_rng(shape[1])
    base = rng.integers(0, 256, (24, *shape)).astype(np.uint8)
    qry = np.clip(base + rng.normal(0, 60, base.shape), 0, 255).astype(np.uint8)
    m = SeqSLAM(image_size=shape, ds=4, chunk_size=5, n_jobs=2).fit(list(base))
    R, Q = m.database_features_.astype(float), m.transform(list(qry)).astype(float)
    sad = np.stack([np.abs(r - Q).sum(axis=1) for r in R])  # row by row: small memory
    if shape == (200, 400):  # the sums the kernel adds pass float32's exact integers
        assert (R.sum(axis=1)[:, None] + Q.sum(axis=1)[None]).min() > 2**24
    np.testing.assert_array_equal(m.difference_matrix(list(qry)), sad * (1.0 / len(R)))
    np.testing.assert_array_equal(m._difference(m.transform(list(qry)), scale=1.0), sad)
    assert len(m._database32()) == -(-R.shape[1] // 32896)  # runs of 32,896 pixels
    assert m._sad_dtype() == (np.float32 if shape == (180, 200) else np.float64)
    whole = m.predict(list(qry))
    with config_context(working_memory=1e-6):
        streamed = m.predict(list(qry))
        _compare(list(base), list(qry), image_size=shape, ds=4, chunk_size=5)
    np.testing.assert_array_equal(streamed.index, whole.index)
    np.testing.assert_array_equal(streamed.score, whole.score)
    assert (whole.index == np.arange(len(qry)))[2:-2].all()


def test_sums_past_float32s_integers_are_exact():
    """Full-range features (0 and 255, as no patch normalisation gives) at 65,794 pixels,
    one past where a sum of absolute differences fits float32: a sum of 255 * 65,794 and an
    odd sum above 2**24 come out exact, in float64, even when float32 is asked for."""
    h, w = 134, 491
    m = SeqSLAM(image_size=(h, w)).fit(list(np.zeros((2, h, w), np.uint8)))
    R = np.zeros((2, h * w), np.uint8)
    R[1] = 255
    m.database_features_ = R
    Q = np.full((2, h * w), 255, np.uint8)
    Q[0, 0] = 254
    expected = np.array([[255 * h * w - 1, 255 * h * w], [1, 0]], np.float64)
    for dtype in (np.float32, np.float64):
        got = m._difference(Q, scale=1.0, dtype=dtype)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(m._difference(Q), expected * 0.5)


def test_lazy_database_features_in_workers_equal_serial():
    from spacp.datasets import make_route

    lazy = make_route(n_frames=300, image_size=(32, 64), conditions=("summer",),
                      random_state=0, lazy=True)["summer"]
    a = SeqSLAM(ds=4, n_jobs=2).transform(lazy)
    b = SeqSLAM(ds=4, n_jobs=1).transform(list(lazy))
    np.testing.assert_array_equal(a, b)


def test_enhancement_along_the_queries_is_the_transposed_problem():
    """enhance="queries" normalises D[i, j] over the queries j - R/2 .. j + R/2: the
    database-axis enhancement of the problem with the roles swapped, transposed (the SAD
    matrix is symmetric and exact); "both" is their mean."""
    rng = np.random.default_rng(4)
    db = list(rng.integers(0, 256, (37, 32, 64), dtype=np.uint8))
    q = list(rng.integers(0, 256, (53, 32, 64), dtype=np.uint8))
    for n_jobs in (1, 2):
        along_q = SeqSLAM(enhance="queries", n_jobs=n_jobs).fit(db).enhanced_matrix(q)
        swapped = SeqSLAM(n_jobs=n_jobs).fit(q).enhanced_matrix(db).T
        # each subtracts its own global minimum
        np.testing.assert_allclose(along_q - np.nanmin(along_q), swapped - np.nanmin(swapped),
                                   rtol=0, atol=1e-12)
        both = SeqSLAM(enhance="both", n_jobs=n_jobs).fit(db).enhanced_matrix(q)
        raw_db = _raw_enhanced(db, q, "database")
        raw_q = _raw_enhanced(db, q, "queries")
        mean = (raw_db + raw_q) / 2
        np.testing.assert_allclose(both, mean - np.nanmin(mean), rtol=0, atol=1e-9)


def _raw_enhanced(db, q, axis, R=10):
    """An independent slow enhancement (no minimum subtracted): numpy windows, ddof=1."""
    s = SeqSLAM()
    F_db, F_q = s.fit(db).transform(db).astype(float), s.transform(q).astype(float)
    D = np.abs(F_db[:, None, :] - F_q[None, :, :]).sum(axis=2)
    M = D if axis == "database" else D.T
    out = np.empty_like(M)
    for i in range(M.shape[0]):
        w = M[max(0, i - R // 2): min(M.shape[0], i + R // 2 + 1)]
        out[i] = (M[i] - w.mean(axis=0)) / w.std(axis=0, ddof=1)
    return out if axis == "database" else out.T


# ------------------------------------------------------------------ streamed queries
def _both_paths(ref, qry, **kw):
    """Matches with the whole matrices in memory and streamed (working_memory too small
    for them), chunk_size small so that the stream has many chunks."""
    from unittest import mock

    from sklearn import config_context

    m = SeqSLAM(**kw).fit(ref)
    whole = m.predict(qry)
    with mock.patch.object(SeqSLAM, "_chunks_streamed", autospec=True,
                           side_effect=SeqSLAM._chunks_streamed) as spy, config_context(working_memory=1e-6):
        streamed = m.predict(qry)
    assert spy.call_count == (kw.get("enhance", "database") == "database")
    return whole, streamed


@pytest.mark.parametrize("chunk_size, ds, n_jobs", [(7, 4, 1), (16, 10, 2), (64, 5, 1),
                                                     (1000, 10, 2), (3, 10, 1), (1, 4, 2)])
def test_streamed_queries_give_the_matches_and_scores_of_the_whole_matrix(
        chunk_size, ds, n_jobs):
    rng = np.random.default_rng(chunk_size)
    base = rng.integers(0, 256, (90, 16, 24)).astype(np.uint8)
    qry = np.clip(base[5:85] + rng.normal(0, 50, (80, 16, 24)), 0, 255).astype(np.uint8)
    whole, streamed = _both_paths(list(base), list(qry), image_size=(16, 24), ds=ds,
                                  chunk_size=chunk_size, n_jobs=n_jobs)
    assert (whole.index >= 0).sum() > 60
    np.testing.assert_array_equal(streamed.index, whole.index)
    np.testing.assert_array_equal(streamed.score, whole.score)  # bit for bit, NaN included


def test_streamed_queries_with_flat_windows_and_against_the_slow_reference():
    from sklearn import config_context

    rng = np.random.default_rng(9)
    frames = rng.integers(0, 256, (40, 16, 16)).astype(np.uint8)
    frames[5:12] = frames[5]
    frames[0] = 77
    whole, streamed = _both_paths(list(frames), list(frames[::-1]), image_size=(16, 16), ds=4,
                                  chunk_size=5)
    np.testing.assert_array_equal(streamed.index, whole.index)
    np.testing.assert_array_equal(streamed.score, whole.score)
    with config_context(working_memory=1e-6):
        _compare(list(frames), list(frames[::-1]), image_size=(16, 16), ds=4, chunk_size=5)


def test_the_enhancement_along_the_queries_keeps_the_whole_matrix():
    """Only the database enhancement (OpenSeqSLAM's) is streamed; the other two normalise
    along the queries and take the whole-matrix path whatever working_memory says."""
    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (40, 16, 16)).astype(np.uint8)
    for enhance in ("queries", "both"):
        whole, streamed = _both_paths(list(base), list(base[::-1]), image_size=(16, 16), ds=4,
                                      enhance=enhance, chunk_size=5)
        np.testing.assert_array_equal(streamed.score, whole.score)


def test_streamed_queries_without_room_for_the_differences_compute_them_twice(monkeypatch):
    """A full disk while the differences are stored: the same matches, from recomputing."""
    import errno
    import tempfile

    real = tempfile.TemporaryFile
    written = []

    class Full:
        def __init__(self, *args, **kwargs):
            self._file = real(*args, **kwargs)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._file.close()

        def seek(self, *args):
            return self._file.seek(*args)

        def write(self, data):
            written.append(len(data))
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "TemporaryFile", Full)
    rng = np.random.default_rng(5)
    base = rng.integers(0, 256, (60, 16, 16)).astype(np.uint8)
    whole, streamed = _both_paths(list(base), list(base[::-1]), image_size=(16, 16), ds=4,
                                  chunk_size=9)
    assert written  # the store was tried, and given up
    np.testing.assert_array_equal(streamed.index, whole.index)
    np.testing.assert_array_equal(streamed.score, whole.score)
