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


def test_bench_seed_lottery_without_neighbors_measures_the_defaults_count(tmp_path,
                                                                        monkeypatch):
    """Before: with no ``--neighbors`` the benchmark set ``n_neighbors=1`` on
    ``default_predictor`` and filed the records as the default's: at 64x32 it measured the
    descent, not the default's nine words. Now it scores the default's count and keys it
    by that count, apart from the records the descent made when it was the default."""
    import json

    from spacp.datasets import make_route

    from helpers import load_benchmark, write_frames

    write_frames(tmp_path, make_route(n_frames=12, image_size=(32, 64),
                                      conditions=("summer", "winter"), random_state=0))
    bench = load_benchmark("bench_seed_lottery")
    assert bench.default_neighbors(tmp_path) == 9
    asked = []

    def run_one(data, fold, seed, n_jobs, setting=None, rounded=True, masses=None,
                phases=None):
        asked.append(list(masses))
        scores = {"direct": 0.5, "database": 0.6, "queries": 0.6, "word_images": 0.6}
        return [{"fold": fold, "seed": seed, "n_vocabularies": 3, "n_neighbors": k,
                 "setting": {**setting, "mass": m, "painting": x, "source_share": y,
                             "n_neighbors": k},
                 "dither": {"flat_blocks": 0.0, "all": scores, "moving": scores}}
                for m, x, y, k in masses]

    monkeypatch.setattr(bench, "run_one", run_one)
    out = tmp_path / "lottery.jsonl"
    old = {"fold": 5, "seed": 0, "n_vocabularies": 3, "n_neighbors": 1,
           "setting": {"segments": None, "words": None, "mass": None, "vocabularies": 3,
                       "pairs": None, "painting": None, "source_share": None},
           "dither": {"flat_blocks": 0.0, "all": {"direct": 0.5, "database": 0.6,
                                                  "queries": 0.6, "word_images": 0.6},
                      "moving": {"direct": 0.5, "database": 0.6, "queries": 0.6,
                                 "word_images": 0.6}}}
    out.write_text(json.dumps(old) + "\n")  # the descent's record, from before
    argv = ["--data", str(tmp_path), "--folds", "5", "--seeds", "0", "--out", str(out),
            "--no-rounded"]
    bench.main(argv)
    assert asked == [[(None, None, None, 9)]]  # not taken for the old record
    bench.main(argv)
    assert len(asked) == 1  # and resumed under its own key
    bench.main(argv + ["--neighbors", "1"])
    assert len(asked) == 1  # the descent's record is there
