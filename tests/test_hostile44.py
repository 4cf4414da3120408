"""A hostile new user's review of the soft assignment as the small frames' default
(``default_predictor(..., n_neighbors=9)`` below 854x480) and of kneighbors' BLAS threads:
each test says what went wrong before its fix."""

import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from spacp import HierarchicalVocabulary


def _blas():
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


@pytest.mark.parametrize("first_ends", [True, False])
def test_overlapping_kneighbors_in_threads_restore_the_processs_blas_threads(monkeypatch,
                                                                            first_ends):
    """Before: two kneighbors calls overlapping in two threads (a thread pool's, or
    ``joblib.parallel_config(backend="threading")`` around a prediction with n_jobs=2)
    could leave the whole process's BLAS on one thread for good: each call's limit saved
    what it found (the other's limit of 1) and restored it, so when the first to open
    closed first and its thread ended, the second restored 1."""
    import spacp.vocabulary as vocabulary

    before = _blas()
    if before == {1}:
        pytest.skip("BLAS runs on one thread here: nothing to restore")
    X = np.random.default_rng(0).random((300, 6)).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=16, depth=2, random_state=0).fit(X)
    want = voc.kneighbors(X, 3)
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    search = vocabulary._nearest_words
    threads = {}

    def paced(*args):  # A opens, B opens, A closes (and its thread ends), B closes
        if threading.current_thread().name == "A":
            a_in.set()
            assert b_in.wait(10)
        else:
            b_in.set()
            assert a_out.wait(10)
            if first_ends:
                threads["A"].join(10)
        return search(*args)

    monkeypatch.setattr(vocabulary, "_nearest_words", paced)
    got, done = {}, threading.Event()

    def run(name):
        if name == "B":
            assert a_in.wait(10)
        got[name] = voc.kneighbors(X, 3)
        if name == "A":
            a_out.set()
            if not first_ends:  # A's thread lives on (a pool's) until B is done
                assert done.wait(10)

    threads.update((n, threading.Thread(target=run, args=(n,), name=n)) for n in "AB")
    for t in threads.values():
        t.start()
    threads["B"].join(30)
    done.set()
    threads["A"].join(30)
    assert set(got) == {"A", "B"}
    assert _blas() == before  # was {1} when A's thread ended first
    for dist, words in got.values():
        np.testing.assert_array_equal(dist, want[0])
        np.testing.assert_array_equal(words, want[1])
