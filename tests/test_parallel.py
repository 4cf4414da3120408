"""Determinism for every n_jobs and backend, Dask included (the `distributed` extra)."""

import numpy as np
import pytest
from joblib import parallel_config

from spacp import AppearanceChangePredictor, HierarchicalVocabulary
from spacp.place_recognition import BriefGist, SeqSLAM


@pytest.fixture(scope="module")
def data(small_route):
    return list(small_route["summer"][:24]), list(small_route["winter"][:24])


def _fit(X, y, **kw):
    return AppearanceChangePredictor(random_state=3, **kw).set_params(
        segmenter__n_segments=80, vocabulary__n_words=81).fit(X[:16], y[:16])


def _assert_same_model(a, b, queries):
    for va, vb in ((a.vocabulary_source_, b.vocabulary_source_),
                   (a.vocabulary_target_, b.vocabulary_target_)):
        np.testing.assert_array_equal(va.cluster_centers_, vb.cluster_centers_)
        np.testing.assert_array_equal(va.word_counts_, vb.word_counts_)
        np.testing.assert_array_equal(va.word_patches_, vb.word_patches_)
    assert (a.dictionary_.counts_ != b.dictionary_.counts_).nnz == 0
    for pa, pb in zip(a.predict(queries), b.predict(queries)):
        np.testing.assert_array_equal(pa, pb)


@pytest.fixture(scope="module")
def serial(data):
    return _fit(*data, n_jobs=1)


@pytest.mark.parametrize("n_jobs", [2, -1])
def test_predictor_is_bit_identical_for_every_n_jobs(data, serial, n_jobs):
    _assert_same_model(serial, _fit(*data, n_jobs=n_jobs), data[0][16:])


def test_threading_backend_is_bit_identical(data, serial):
    with parallel_config(backend="threading"):
        _assert_same_model(serial, _fit(*data, n_jobs=2), data[0][16:])


def test_vocabulary_words_do_not_depend_on_n_jobs():
    X = np.random.default_rng(0).random((3000, 20)).astype(np.float32)
    a = HierarchicalVocabulary(n_words=256, random_state=0, n_jobs=1).fit(X)
    b = HierarchicalVocabulary(n_words=256, random_state=0, n_jobs=2).fit(X)
    np.testing.assert_array_equal(a.cluster_centers_, b.cluster_centers_)
    np.testing.assert_array_equal(a.predict(X), b.predict(X))


def test_matches_do_not_depend_on_n_jobs(data):
    db, q = data[1], data[0]
    a = SeqSLAM(ds=4, n_jobs=1).fit(db).predict(q)
    b = SeqSLAM(ds=4, n_jobs=2).fit(db).predict(q)
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_array_equal(a.score, b.score)


def test_dask_cluster_gives_identical_results(data, serial):
    """joblib's dask backend on a LocalCluster: no spacp code knows about Dask."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster), parallel_config(backend="dask"):
        model = _fit(*data, n_jobs=2)
        _assert_same_model(serial, model, data[0][16:])
        matches = BriefGist().fit(data[1]).predict(model.predict(data[0][16:]))
    expected = BriefGist().fit(data[1]).predict(serial.predict(data[0][16:]))
    np.testing.assert_array_equal(matches.index, expected.index)


def test_lazy_sequences_load_in_the_workers_with_identical_results(data, serial, tmp_path):
    """A lazily rendered route and a folder of files are sent to the workers as sequences
    (each worker renders or reads its frames): the same model as from in-memory lists."""
    from spacp._io import write_image
    from spacp.datasets import load_aligned, make_route

    lazy = make_route(n_frames=60, image_size=(60, 107), random_state=0, lazy=True)
    X, y = lazy["summer"][:16], lazy["winter"][:16]
    model = AppearanceChangePredictor(random_state=3, n_jobs=2).set_params(
        segmenter__n_segments=80, vocabulary__n_words=81).fit(X, y)
    _assert_same_model(serial, model, data[0][16:])
    for c in ("summer", "winter"):
        for i, im in enumerate(lazy[c][:16]):
            write_image(tmp_path / c / f"{i:03d}.png", im)
    files = load_aligned(tmp_path)
    model = AppearanceChangePredictor(random_state=3, n_jobs=2, memory=tmp_path / "cache")
    model = model.set_params(segmenter__n_segments=80, vocabulary__n_words=81).fit(
        files["summer"], files["winter"])
    _assert_same_model(serial, model, data[0][16:])
    np.testing.assert_array_equal(np.stack(model.predict(lazy["summer"][16:20])),
                                  np.stack(serial.predict(data[0][16:20])))


@pytest.fixture(scope="module")
def dask_deployment():
    """A real deployment on the loopback: a ``dask scheduler`` and two ``dask worker``
    processes (not a LocalCluster), stopped afterwards."""
    distributed = pytest.importorskip("dask.distributed")
    import socket
    import subprocess
    import sys
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    cli = [sys.executable, "-m", "distributed.cli.dask_{}"]
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [subprocess.Popen(cli[:2] + [cli[2].format("scheduler"), "--host", "127.0.0.1",
                                          "--port", str(port), "--dashboard-address", ":0"],
                              **quiet)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                cli[:2] + [cli[2].format("worker"), address, "--nthreads", "1",
                           "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
                **quiet))
        client = distributed.Client(address, timeout=60)
        deadline = time.monotonic() + 60
        while len(client.scheduler_info()["workers"]) < 2:
            if time.monotonic() > deadline:
                pytest.fail("the dask workers did not connect within 60 s")
            time.sleep(0.2)
        yield client
        client.close()
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_real_dask_deployment_gives_results_identical_to_one_job(data, serial,
                                                                 dask_deployment, tmp_path):
    """Fit, predict and every matcher under joblib's dask backend, with the work in other
    processes: bit-identical to n_jobs=1 (SeqSLAM's threaded kernels write into shared
    arrays, so they must stay in this process whatever the backend)."""
    from spacp._io import write_image
    from spacp.datasets import load_sequence
    from spacp.place_recognition import FabMap

    db, q = data[1], data[0]
    # SeqSLAM splits its columns into threads only past 64 queries: 150 frames, 32x64
    rng = np.random.default_rng(0)
    sdb = list(rng.integers(0, 256, (150, 32, 64), dtype=np.uint8))
    sq = [np.clip(f + rng.integers(-30, 30, f.shape), 0, 255).astype(np.uint8) for f in sdb]
    for i, im in enumerate(sdb):
        write_image(tmp_path / f"{i:03d}.png", im)
    with pytest.warns(UserWarning, match="grey image promoted"):
        lazy_db = load_sequence(tmp_path)
    expected = {name: make().fit(db).predict(q) for name, make in (
        ("brief_gist", BriefGist),
        ("fabmap", lambda: FabMap(n_words=32, random_state=0)))}
    with parallel_config(backend="dask"):
        model = _fit(*data, n_jobs=2)
        _assert_same_model(serial, model, data[0][16:])
        got = {"seqslam": SeqSLAM(ds=10, n_jobs=2).fit(sdb).predict(sq),
               "brief_gist": BriefGist().fit(db).predict(q),
               "fabmap": FabMap(n_words=32, random_state=0).fit(db).predict(q)}
        D = SeqSLAM(ds=10, n_jobs=2).fit(sdb).difference_matrix(sq)
        lazy = SeqSLAM(ds=10, n_jobs=2).fit(lazy_db).predict(sq)
    one = SeqSLAM(ds=10, n_jobs=1).fit(sdb)
    expected["seqslam"] = one.predict(sq)
    np.testing.assert_array_equal(D, one.difference_matrix(sq))
    for name, m in got.items():
        np.testing.assert_array_equal(m.index, expected[name].index, err_msg=name)
        np.testing.assert_array_equal(m.score, expected[name].score, err_msg=name)
    np.testing.assert_array_equal(lazy.index, expected["seqslam"].index)
    np.testing.assert_array_equal(lazy.score, expected["seqslam"].score)


def test_fitted_parts_keep_their_stages_n_jobs_and_verbose(data, tmp_path, capsys):
    """fit lends the vocabularies and dictionaries the predictor's n_jobs and verbose for
    the fit only: the fitted parts (and a model file) carry their stages' own, so that a
    model fitted with n_jobs=-1 does not quantise on every core in each prediction worker."""
    from spacp import load, save

    X, y = data
    for stage_jobs in (None, 1):
        acp = AppearanceChangePredictor(random_state=0, n_jobs=-1, verbose=1,
                                        n_vocabularies=2).set_params(
            segmenter__n_segments=60, vocabulary__n_words=16,
            vocabulary__n_jobs=stage_jobs).fit(X[:6], y[:6])
        parts = [acp.vocabulary_source_, acp.vocabulary_target_,
                 *acp.extra_vocabularies_source_, *acp.extra_vocabularies_target_]
        assert [(v.n_jobs, v.verbose) for v in parts] == [(stage_jobs, 0)] * 4
        assert [d.n_jobs for d in (acp.dictionary_, *acp.extra_dictionaries_)] == [None] * 2
        assert acp.vocabulary.n_jobs == stage_jobs  # the stage itself untouched
        save(acp, tmp_path / "m.spacp")
        back = load(tmp_path / "m.spacp")
        assert back.vocabulary_source_.n_jobs == stage_jobs
        assert back.vocabulary_source_.verbose == 0
        np.testing.assert_array_equal(back.predict(X[8]), acp.predict(X[8]))
    capsys.readouterr()


def test_prediction_quantises_with_the_vocabulary_stages_n_jobs(data, monkeypatch):
    """A fitted vocabulary that carries another n_jobs (a model file written before fit
    gave the fitted parts back their stages' n_jobs carries the fit's) quantises a
    prediction with the stage's own: one thread in each worker, not every core."""
    import spacp.vocabulary as vocabulary

    X, y = data
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=60, vocabulary__n_words=16).fit(X[:6], y[:6])
    expected = acp.predict(X[8:10])
    acp.vocabulary_source_.set_params(n_jobs=-1)  # as such a file loads
    seen = []
    real = vocabulary.n_threads
    monkeypatch.setattr(vocabulary, "n_threads", lambda n: seen.append(n) or real(n))
    for got, want in zip(acp.predict(X[8:10]), expected):
        np.testing.assert_array_equal(got, want)
    assert seen and set(seen) == {None}
    assert acp.vocabulary_source_.n_jobs == -1  # the fitted part itself untouched
    seen.clear()
    acp.set_params(vocabulary__n_jobs=2).predict(X[8])
    assert set(seen) == {2}
