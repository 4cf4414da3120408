"""OnlineSeqSLAM: the batch's matches frame by frame, bounded memory, relocalisation."""

import warnings

import numpy as np
import pytest

import spacp
from spacp.metrics import precision_recall
from spacp.place_recognition import OnlineMatches, OnlineSeqSLAM, SeqSLAM
from spacp.place_recognition import _seqslam_kernels as batch_kernels
from spacp.place_recognition.seqslam import velocity_offsets


def _frames(n, shape=(32, 64), seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, *shape), dtype=np.uint8)


def _noisy(frames, seed=1, amount=40):
    rng = np.random.default_rng(seed)
    return np.clip(frames.astype(int) + rng.integers(-amount, amount, frames.shape),
                   0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def route():
    db = _frames(70)
    return db, _noisy(db[5:55])


def _stream(online, frames, sizes=None):
    """Every decided query, fed one frame at a time (sizes None) or in batches."""
    parts = []
    if sizes is None:
        parts = [online.update(f) for f in frames]
    else:
        i = 0
        for s in sizes:
            parts.append(online.update_many(list(frames[i:i + s])))
            i += s
        assert i == len(frames)
    parts.append(online.finish())
    return OnlineMatches.concatenate(parts)


def _batch_lo(batch, queries):
    """The batch's global minimum of the raw enhanced matrix (what it subtracts)."""
    q = batch.transform(list(queries))
    sad = batch._difference(q, scale=1.0, dtype=batch._sad_dtype())
    n_ref, n_q = sad.shape
    half = batch.contrast_window // 2
    raw = np.zeros((n_ref, n_q))
    if batch.enhance in ("database", "both"):
        batch_kernels.enhance(sad, half, raw, 0, n_q)
    if batch.enhance in ("queries", "both"):
        along = np.empty((n_q, n_ref))
        batch_kernels.enhance(np.ascontiguousarray(sad.T), half, along, 0, n_ref)
        raw = (raw + along.T) * 0.5 if batch.enhance == "both" else along.T
    return np.fmin.reduce(raw, axis=None)


@pytest.mark.parametrize("enhance", ["database", "queries", "both"])
@pytest.mark.parametrize("ds", [3, 4, 10])
def test_equals_batch(route, enhance, ds):
    db, queries = route
    for n_q in (len(queries), ds + 2, ds + 1, ds, 2):  # streams shorter than a trajectory
        qs = queries[:n_q]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the batch's and finish's "no match" warnings
            batch = SeqSLAM(ds=ds, enhance=enhance).fit(list(db))
            expected = batch.predict(list(qs))
            online = OnlineSeqSLAM(ds=ds, enhance=enhance).fit(list(db))
            got = _stream(online, qs)
        np.testing.assert_array_equal(got.query, np.arange(n_q))
        np.testing.assert_array_equal(got.index, expected.index)
        np.testing.assert_array_equal(np.isnan(got.score), np.isnan(expected.score))
        if n_q == len(queries):
            assert expected.n_candidates > 30
            # with the batch's own shift the scores are the batch's, bit for bit: the
            # columns, the enhancement and the sums are the batch's arithmetic
            online = OnlineSeqSLAM(ds=ds, enhance=enhance).fit(list(db))
            online._offset = _batch_lo(batch, qs)
            np.testing.assert_array_equal(_stream(online, qs).score, expected.score)


def test_large_thumbnails_equal_batch():
    """Thumbnails of 80,000 pixels, whose sums of absolute differences float32 cannot hold:
    the stream keeps them in float64 as the batch does, and its scores are the batch's bit
    for bit."""
    db = _frames(24, shape=(200, 400), seed=5)
    qs = _noisy(db[2:22], amount=60)
    batch = SeqSLAM(image_size=(200, 400), ds=4, enhance="both").fit(list(db))
    expected = batch.predict(list(qs))
    online = OnlineSeqSLAM(image_size=(200, 400), ds=4, enhance="both").fit(list(db))
    online._offset = _batch_lo(batch, qs)
    got = _stream(online, qs)
    assert online._sad.dtype == np.float64
    np.testing.assert_array_equal(got.index, expected.index)
    np.testing.assert_array_equal(got.score, expected.score)
    assert (expected.index == np.arange(2, 22))[2:-2].all()


def test_batches_of_any_size_give_the_same_answers(route):
    db, queries = route
    one = _stream(OnlineSeqSLAM(ds=6, enhance="both").fit(list(db)), queries)
    for sizes in ([len(queries)], [1, 7, 0, 13, 29], [3] * 16 + [2]):
        m = _stream(OnlineSeqSLAM(ds=6, enhance="both").fit(list(db)), queries, sizes)
        for field in ("query", "index", "score"):
            np.testing.assert_array_equal(getattr(m, field), getattr(one, field))


def test_predict_streams_a_copy(route):
    db, queries = route
    online = OnlineSeqSLAM(ds=4, trajectory="trailing").fit(list(db))
    first = online.update_many(list(queries[:7]))
    m = online.predict(list(queries))
    assert online.n_seen_ == 7  # its own stream untouched
    fresh = _stream(OnlineSeqSLAM(ds=4, trajectory="trailing").fit(list(db)), queries)
    np.testing.assert_array_equal(m.index, fresh.index)
    np.testing.assert_array_equal(m.score, fresh.score)
    rest = OnlineMatches.concatenate([first, _stream(online, queries[7:])])  # goes on
    assert rest.query.tolist() == list(range(len(queries)))
    np.testing.assert_array_equal(rest.index, fresh.index)


def test_latency_centred_and_along_queries(route):
    db, queries = route
    for enhance, latency in (("database", 5), ("queries", 10), ("both", 10)):
        online = OnlineSeqSLAM(enhance=enhance).fit(list(db))
        assert online.latency_ == latency
        for t, frame in enumerate(queries[:20]):
            m = online.update(frame)
            expected = [t - latency] if t >= latency else []
            assert m.query.tolist() == expected
    trailing = OnlineSeqSLAM(trajectory="trailing").fit(list(db))
    assert trailing.latency_ == 0
    assert [trailing.update(f).query.tolist() for f in queries[:3]] == [[0], [1], [2]]


def _slow_trailing(DD, ds, offs, match_window):
    """Trajectories ending at every query: DD (n_ref, n_q), NaN as inf."""
    n_ref, n_q = DD.shape
    DD = np.where(np.isnan(DD), np.inf, DD)
    out = []
    for j in range(n_q):
        if j < ds:
            out.append(-1)
            continue
        score, end = np.full(n_ref, np.inf), np.zeros(n_ref, int)
        for s in range(n_ref):
            for o in offs:
                rows = s + o
                total = sum(DD[r, j - ds + t] if r < n_ref else np.inf
                            for t, r in enumerate(rows))
                if total < score[s]:
                    score[s], end[s] = total, rows[-1]
        best = int(np.argmin(score))
        out.append(int(end[best]) if np.isfinite(score[best]) else -1)
    return np.array(out)


def test_trailing_equals_a_slow_reference(route):
    db, queries = route
    db, queries = db[:40], queries[:30]
    batch = SeqSLAM(ds=4).fit(list(db))
    DD = batch.enhanced_matrix(list(queries))
    ds, _, offs = velocity_offsets(4)
    expected = _slow_trailing(DD, ds, offs, 10)
    got = _stream(OnlineSeqSLAM(ds=4, trajectory="trailing").fit(list(db)), queries)
    np.testing.assert_array_equal(got.index, expected)
    assert (got.index[ds:] >= 0).all() and got.index[ds:].max() < len(db)
    # the scores are ratios as the centred ones: in (0, 1], higher (less negative) worse
    assert np.all((got.score[ds:] < 0) & (got.score[ds:] >= -1))


def test_memory_does_not_grow_with_the_stream():
    db = _frames(40, (16, 16), seed=3)
    online = OnlineSeqSLAM(image_size=(16, 16), ds=6, enhance="both").fit(list(db))

    def held():  # every array the matcher holds, counted independently of stream_nbytes
        return sum(v.nbytes for v in vars(online).values() if isinstance(v, np.ndarray))

    start, start_stream = held(), online.stream_nbytes()
    frames = _noisy(np.concatenate([db] * 25), seed=4)  # 1,000 frames, fed 10 times
    decided = 0
    for _ in range(10):
        decided += len(online.update_many(frames))
        assert held() == start and online.stream_nbytes() == start_stream
    assert online.n_seen_ == 10_000 and decided == 10_000 - online.latency_
    # O(database x ds): the rings are a few columns, not one per query
    assert start_stream < 40 * 8 * 30


@pytest.fixture(scope="module")
def leaving_route():
    """A stream that follows the database, leaves it for 100 frames, then comes back."""
    world = _frames(500, seed=5)
    db = world[:300]
    stream = np.concatenate([world[0:100], world[350:450], world[150:250]])
    truth = np.concatenate([np.arange(100), np.full(100, -1), np.arange(150, 250)])
    return db, _noisy(stream, seed=6), truth


def test_relocalises_after_leaving_the_map(leaving_route):
    db, stream, truth = leaving_route
    online = OnlineSeqSLAM().fit(list(db))
    m = _stream(online, stream)
    back = np.arange(200 + 10, 295)  # back on the map, a trajectory after the return
    np.testing.assert_array_equal(m.index[back], truth[back])
    np.testing.assert_array_equal(m.index[5:90], truth[5:90])
    # off the map, the scores are worse than on it: a threshold separates them
    off, on = m.score[110:190], m.score[back]
    assert np.nanmax(off) < np.nanmin(on)


def test_relocalises_on_real_frames(nordland_small):
    summer, winter = nordland_small["summer"], nordland_small["winter"]
    db = list(summer[0:500])
    stream = list(winter[0:150]) + list(winter[1200:1300]) + list(winter[300:500])
    truth = np.concatenate([np.arange(150), np.full(100, -1), np.arange(300, 500)])
    m = _stream(OnlineSeqSLAM().fit(db), stream)
    correct = np.abs(m.index - truth) <= 5
    before, after = correct[5:145].mean(), correct[265:445].mean()
    assert after >= 0.6 and after >= before - 0.15, (before, after)


def test_real_frames_equal_batch(nordland_small):
    summer, winter = nordland_small["summer"], nordland_small["winter"]
    db, qs = list(summer[400:800]), list(winter[400:800])
    for enhance in ("database", "queries"):
        batch = SeqSLAM(enhance=enhance).fit(db).predict(qs)
        online = _stream(OnlineSeqSLAM(enhance=enhance).fit(db), qs, [100] * 4)
        np.testing.assert_array_equal(online.index, batch.index)
        f = [precision_recall(m.score, m.index, database_places=np.arange(len(db)))
             .max_f_score() for m in (batch, online)]
        assert abs(f[0] - f[1]) <= 0.01 and f[0] > 0.5, f


def test_save_load_round_trip(tmp_path, route):
    db, queries = route
    online = OnlineSeqSLAM(ds=4, trajectory="trailing").fit(list(db))
    online.update_many(list(queries[:20]))  # mid-stream: the stream is not saved
    spacp.save(online, tmp_path / "map.spacp")
    loaded = spacp.load(tmp_path / "map.spacp")
    assert isinstance(loaded, OnlineSeqSLAM) and loaded.n_seen_ == 0
    assert loaded.get_params() == online.get_params()
    np.testing.assert_array_equal(loaded.database_features_, online.database_features_)
    fresh = _stream(online.reset(), queries)
    again = _stream(loaded, queries)
    np.testing.assert_array_equal(again.index, fresh.index)
    np.testing.assert_array_equal(again.score, fresh.score)
    loaded.frame_shape_ = np.array([1, 64])  # a tampered map: refused, naming the field
    with pytest.raises(ValueError, match=r"frame_shape_ \[1, 64\] is not the shape"):
        loaded._spacp_check_state()
    # the file holds the map, not the stream's rings
    assert (tmp_path / "map.spacp").stat().st_size < online.database_features_.nbytes + 20_000


def test_from_a_fitted_seqslam(route):
    db, queries = route
    batch = SeqSLAM(ds=6, enhance="queries").fit(list(db))
    online = OnlineSeqSLAM.from_matcher(batch)
    assert online.get_params()["enhance"] == "queries" and online.trajectory == "centred"
    np.testing.assert_array_equal(_stream(online, queries).index,
                                  batch.predict(list(queries)).index)
    with pytest.raises(TypeError, match="BriefGist"):
        OnlineSeqSLAM.from_matcher(spacp.place_recognition.BriefGist())
    with pytest.raises(ValueError, match="image_size"):
        OnlineSeqSLAM.from_matcher(batch, image_size=(16, 32))


def test_bad_input(route):
    db, queries = route
    online = OnlineSeqSLAM().fit(list(db))
    with pytest.raises(ValueError, match=r"frame 0 has shape \(16, 64\).*\(32, 64\) \(a different size"):
        online.update(queries[0][:16])
    with pytest.raises(ValueError, match=r"frame 0 has shape \(32, 64, 3\).*number of channels"):
        online.update(np.repeat(queries[0][..., None], 3, axis=2))
    with pytest.raises(ValueError, match=r"frames\[1\]: frame 1 has shape"):
        online.update_many([queries[0], queries[0][:, :32]])
    with pytest.raises(ValueError, match="one array of shape"):
        online.update_many(queries[0])
    with pytest.raises(ValueError, match="no frame"):
        online.finish()
    online.update(queries[0])
    with pytest.warns(UserWarning, match="no query has a match"):
        assert online.finish().index.tolist() == [-1]
    with pytest.raises(ValueError, match="finished"):
        online.update(queries[1])
    with pytest.raises(ValueError, match="at least 2 frames"):
        OnlineSeqSLAM().fit(list(db[:1]))
    with pytest.raises(ValueError, match="match_window"):
        OnlineSeqSLAM(match_window=20).fit(list(db[:15]))
    with pytest.raises(ValueError, match="trajectory"):
        OnlineSeqSLAM(trajectory="causal").fit(list(db))
    online = OnlineSeqSLAM().fit(list(db))
    online.update(queries[0])
    online.set_params(image_size=(16, 32))  # the features would not fit the map's
    with pytest.raises(ValueError, match="image_size changed since the stream started"):
        online.update(queries[1])
    with pytest.raises(ValueError, match="image_size=.*fitted with"):
        online.reset()
    other = OnlineSeqSLAM().fit(list(db))
    other.database_features_ = spacp.place_recognition.BriefGist().fit(
        list(db[:3])).database_features_  # a map of another matcher
    with pytest.raises(ValueError, match="database_features_ is a uint8 array of shape "
                                         r"\(3, 96\); expected uint8 \(n_database, 2048\)"):
        other.reset()
    frozen = db.copy()
    OnlineSeqSLAM().fit(list(db)).update_many(list(db[:12]))
    np.testing.assert_array_equal(db, frozen)  # nothing the user passed is modified


def test_update_many_refuses_a_bad_frame_before_feeding_any(route):
    """A bad frame late in a long batch used to leave the earlier 256-frame blocks fed and
    their decided queries lost with the exception; now nothing is fed."""
    db, queries = route
    online = OnlineSeqSLAM(ds=4).fit(list(db))
    online.update_many(list(queries[:3]))
    long = [queries[i % len(queries)] for i in range(300)]
    bad = long[:290] + [queries[0][:16]] + long[291:]
    with pytest.raises(ValueError, match=r"frames\[290\]: frame 293 has shape \(16, 64\)"):
        online.update_many(bad)
    assert online.n_seen_ == 3
    rest = OnlineMatches.concatenate([online.update_many(list(queries[3:])), online.finish()])
    batch = SeqSLAM(ds=4).fit(list(db)).predict(list(queries))
    np.testing.assert_array_equal(rest.query, np.arange(1, len(queries)))
    np.testing.assert_array_equal(rest.index, batch.index[1:])


def test_update_many_takes_an_iterator_and_update_names_a_batch(route):
    db, queries = route
    online = OnlineSeqSLAM(ds=4).fit(list(db))
    m = OnlineMatches.concatenate([online.update_many(iter(list(queries))), online.finish()])
    np.testing.assert_array_equal(m.index, SeqSLAM(ds=4).fit(list(db)).predict(
        list(queries)).index)
    online.reset()
    with pytest.raises(TypeError, match="sequence of frames.*got NoneType"):
        online.update_many(None)
    with pytest.raises(ValueError, match="update takes one frame, got 3 frames.*update_many"):
        online.update(list(queries[:3]))
    with pytest.raises(ValueError, match="update takes one frame, got 3 frames"):
        online.update(queries[:3])  # an (n, H, W) stack of grey frames
    assert online.n_seen_ == 0


def test_fit_warns_when_no_trajectory_fits_the_database(route):
    db, _ = route
    with pytest.warns(UserWarning, match="ds=100 needs trajectories over at least 81 "
                                         "database frames, but the database has 70"):
        OnlineSeqSLAM(ds=100).fit(list(db))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        OnlineSeqSLAM(ds=10).fit(list(db))
