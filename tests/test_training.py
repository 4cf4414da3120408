"""fit in two passes and bounded memory (spacp._training): the same model as fitting the
stages on every image held in memory below the cap, deterministic above it for every
n_jobs and backend, pass 2 read back from memory=, and a killed fit resumed from it."""

import numpy as np
import pytest
from joblib import parallel_config

import spacp._image_features as features_module
import spacp._training as training
import spacp.predictor as predictor_module
from spacp import AppearanceChangePredictor
from spacp.vocabulary import _TrainingSample


@pytest.fixture(scope="module")
def pairs(small_route):
    return list(small_route["summer"][:14]), list(small_route["winter"][:14])


def _acp(**kw):
    return AppearanceChangePredictor(random_state=4, **kw).set_params(
        segmenter__n_segments=70, vocabulary__n_words=64, vocabulary__depth=3)


def _same(a, b):
    for va, vb in ((a.vocabulary_source_, b.vocabulary_source_),
                   (a.vocabulary_target_, b.vocabulary_target_)):
        for name in ("node_centers_", "node_first_child_", "word_counts_", "word_patches_"):
            np.testing.assert_array_equal(getattr(va, name), getattr(vb, name), err_msg=name)
        assert va.n_samples_fit_ == vb.n_samples_fit_
    assert a.dictionary_.counts_.shape == b.dictionary_.counts_.shape
    assert (a.dictionary_.counts_ != b.dictionary_.counts_).nnz == 0
    np.testing.assert_array_equal(a.dictionary_.source_fallback_, b.dictionary_.source_fallback_)
    np.testing.assert_array_equal(a.aligned_patches_, b.aligned_patches_)


@pytest.fixture(scope="module")
def in_memory(pairs):
    """The reference: the stages' own fit on every image's features, held in memory."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(predictor_module, "_streams", lambda *a: False)
        return _acp().fit(*pairs)


@pytest.mark.parametrize("keep", [True, False], ids=["labels kept", "pass 2 recomputes"])
def test_below_the_cap_the_streamed_fit_is_the_in_memory_fit(pairs, in_memory, keep,
                                                              monkeypatch):
    monkeypatch.setattr(training, "KEEP_BYTES", training.KEEP_BYTES if keep else 0)
    monkeypatch.setattr(training, "_TASK_PIXELS", 1)  # one pair a task: many partial sums
    _same(in_memory, _acp().fit(*pairs))
    _same(in_memory, _acp(n_jobs=2).fit(*pairs))


def test_a_vocabulary_subclass_that_changes_fit_takes_the_in_memory_path(pairs, in_memory):
    from spacp import HierarchicalVocabulary

    calls = []

    class Counting(HierarchicalVocabulary):
        def fit_transform(self, X, y=None):
            calls.append(len(X))
            return super().fit_transform(X, y)

    acp = _acp().set_params(vocabulary=Counting(n_words=64, depth=3)).fit(*pairs)
    assert calls == [14, 14]
    _same(in_memory, acp)


def _capped(n_jobs=None, memory=None):
    return _acp(n_jobs=n_jobs, memory=memory).set_params(vocabulary__max_samples=400)


def test_above_the_cap_the_fit_is_the_same_for_every_n_jobs_backend_and_pass_2(
        pairs, monkeypatch, tmp_path):
    ref = _capped().fit(*pairs)
    assert ref.vocabulary_source_.n_samples_fit_ == 400
    n = ref.vocabulary_source_.word_counts_.sum()
    assert n > 400 * 2  # every superpixel has its word, not only the sample
    np.testing.assert_array_equal(ref.dictionary_.counts_.sum(axis=1).A1 > 0,
                                  ref.vocabulary_source_.word_counts_ > 0)
    _same(ref, _capped(n_jobs=2).fit(*pairs))
    with parallel_config(backend="threading"):
        _same(ref, _capped(n_jobs=2).fit(*pairs))
    monkeypatch.setattr(training, "KEEP_BYTES", 0)
    _same(ref, _capped(n_jobs=2, memory=tmp_path).fit(*pairs))
    _same(ref, _capped(memory=tmp_path).fit(*pairs))  # pass 1 and 2 from the cache
    other = _acp().set_params(vocabulary__max_samples=400, random_state=5).fit(*pairs)
    assert not np.array_equal(other.vocabulary_source_.node_centers_,
                              ref.vocabulary_source_.node_centers_)


def test_above_the_cap_the_fit_is_the_same_on_a_dask_cluster(pairs):
    distributed = pytest.importorskip("dask.distributed")
    ref = _capped().fit(*pairs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster), parallel_config(backend="dask"):
        model = _capped(n_jobs=2).fit(*pairs)
    _same(ref, model)


def _slow_sample(blocks, cap, base):
    """Every descriptor's key from its image's stream, the cap smallest, in input order."""
    keys = np.concatenate([np.random.default_rng([base, 1, i]).random(len(b))
                           for i, b in enumerate(blocks)])
    D = np.concatenate(blocks)
    if cap is None or len(D) <= cap:
        return D
    return D[np.sort(np.argsort(keys, kind="stable")[:cap])]


@pytest.mark.parametrize("cap", [None, 1, 37, 250, 1000, 2000])
@pytest.mark.parametrize("pending", [1, 50, 1 << 18])
def test_the_training_sample_is_the_cap_smallest_keys_however_it_is_merged(
        cap, pending, monkeypatch):
    rng = np.random.default_rng(0)
    blocks = [rng.random((int(n), 3)).astype(np.float32) for n in rng.integers(0, 90, 30)]
    monkeypatch.setattr(_TrainingSample, "_PENDING", pending)
    sample = _TrainingSample(cap, base=11)
    for b in blocks:
        sample.add(b)
        if sample._held is not None:  # never more than the cap held, besides the pending
            assert len(sample._held[0]) == cap and sample._n_pending <= pending + 90
    D, n = sample.descriptors()
    assert n == sum(map(len, blocks))
    np.testing.assert_array_equal(D, _slow_sample(blocks, cap, 11))
    assert sample._held is None and not sample._blocks  # handed over, nothing kept


def test_ties_at_the_threshold_go_to_the_earliest_descriptors():
    from spacp.vocabulary import _smallest

    keys = np.array([0.5, 0.1, 0.5, 0.5, 0.2])
    np.testing.assert_array_equal(_smallest(keys, np.arange(5), 3), [0, 1, 4])
    np.testing.assert_array_equal(_smallest(keys, np.array([4, 0, 3, 1, 2]), 3), [1, 3, 4])


class _Counter:
    def __init__(self, monkeypatch):
        self.n = 0
        real = features_module.segment_prepared

        def counting(*args):
            self.n += 1
            return real(*args)

        monkeypatch.setattr(features_module, "segment_prepared", counting)


def test_pass_2_reads_memory_or_recomputes_but_never_keeps_label_maps_past_the_budget(
        pairs, monkeypatch, tmp_path):
    counter = _Counter(monkeypatch)
    _acp().fit(*pairs)
    assert counter.n == 28  # small: the label maps are kept between the passes
    monkeypatch.setattr(training, "KEEP_BYTES", 0)
    counter.n = 0
    _acp().fit(*pairs)
    assert counter.n == 56  # past the budget, no memory=: pass 2 segments again
    counter.n = 0
    _acp(memory=tmp_path).fit(*pairs)
    assert counter.n == 28  # with memory=: pass 2 reads pass 1's results back


def test_a_killed_fit_resumes_from_memory(pairs, in_memory, monkeypatch, tmp_path):
    from spacp.datasets import ImageSequence

    X, y = pairs
    state = {"fail_at": 9}

    def load(i):
        if i == state["fail_at"]:
            raise KeyboardInterrupt  # the user stops the run while it reads y[9]
        return y[i]

    target = ImageSequence(load, [f"{i:03d}" for i in range(len(y))], y[0].shape)
    monkeypatch.setattr(training, "KEEP_BYTES", 0)
    with pytest.raises(KeyboardInterrupt):
        _acp(memory=tmp_path).fit(X, target)
    state["fail_at"] = None
    counter = _Counter(monkeypatch)
    resumed = _acp(memory=tmp_path).fit(X, target)
    assert counter.n == len(y) - 9  # X and y[:9] came from the cache, pass 2 as well
    _same(in_memory, resumed)


def test_bad_descriptors_are_named_by_image(pairs, monkeypatch):
    X, y = pairs
    real, bad = features_module.describe_prepared, float(np.asarray(y[3]).mean())

    def broken(descriptor, seg, pixels):
        D = real(descriptor, seg, pixels)
        if float(np.asarray(seg.image).mean()) == bad:
            D = D.copy()
            D[0, 0] = np.nan
        return D

    monkeypatch.setattr(features_module, "describe_prepared", broken)
    with pytest.raises(ValueError, match=r"y\[3\] has NaN or inf descriptors"):
        _acp().fit(X, y)


def test_verbose_shows_both_passes(pairs, capsys):
    _acp(verbose=1).set_params(vocabulary__max_samples=400).fit(*pairs)
    err = capsys.readouterr().err
    for what in ("describe source", "describe target", "words, patches and counts",
                 "max_samples=400"):
        assert what in err


def _resident_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 2**20


@pytest.mark.skipif(training._malloc_trim() is None, reason="needs glibc's malloc_trim")
def test_release_free_memory_returns_freed_heap_to_the_os():
    # what fit runs into: once a large array is freed glibc serves blocks of a few MB from
    # its heap, and a heap with holes stays resident after the blocks are freed
    np.ones(24 * 2**20, np.uint8)  # freed at once: the mmap threshold rises to 24 MB
    blocks = [np.ones(2**20, np.uint8) for _ in range(300)]
    kept = blocks[::10]  # holes, so that the heap's top cannot simply shrink
    del blocks
    before = _resident_mb()
    training.release_free_memory()
    assert before - _resident_mb() > 100  # about 270 MB of holes go back
    assert sum(int(b[0]) for b in kept) == len(kept)  # what is still used is untouched
