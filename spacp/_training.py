"""Fitting SP-ACP in bounded memory: two passes over the training pairs.

Pass 1, one condition after the other: the images are described in chunks and every
image's descriptors are offered to its vocabulary's training sample (at most
``max_samples`` descriptors are held, see ``vocabulary._TrainingSample``); the tree is built
from the sample. Pass 2 goes over the pairs again, in chunks: every image's features (kept
from pass 1 when all the label maps fit in ``KEEP_BYTES``, else read back from ``memory=``
or recomputed), their words, their share of the word patches, the pair's share of the
aligned patches (the target image's patches over the source superpixels, summed by source
word: what ``painting="aligned"`` paints) and the pair's pixel co-occurrences. What the fit
holds is the two samples, the word-patch and aligned-patch sums, the counts and one chunk:
it does not grow with the number of pairs.

Below the cap the result is bit for bit the one of fitting the stages on every image held in
memory (the path a vocabulary or a dictionary of another kind takes): the sample is every
descriptor in order, the patch sums are added image by image in the same order, and the
counts are integers.
"""

import ctypes
import functools

import numpy as np
from joblib import effective_n_jobs

from ._image_features import _described
from ._image_features import _features as features
from ._parallel import parallel_map
from ._progress import Progress
from ._validation import as_memory, image_shapes
from .dictionary import count_pairs, sum_counts
from .types import Segmentation, SuperpixelFeatures, WordMap
from .vocabulary import _PatchSums, patch_terms, quantiser, word_sums

__all__ = ["fit_streaming", "KEEP_BYTES"]

# label maps (int32) of both conditions held between the passes up to this many bytes;
# beyond it pass 2 reads them from memory= or recomputes them
KEEP_BYTES = 256 * 2**20
# pixels a pass-2 task handles (pairs per task: at least one, at most 32)
_TASK_PIXELS = 2**20


@functools.cache
def _malloc_trim():
    try:
        return ctypes.CDLL(None).malloc_trim
    except (AttributeError, OSError):  # not glibc
        return None


def release_free_memory():
    """Give the heap memory the C allocator holds free back to the operating system.

    glibc keeps freed blocks below its mmap threshold (which rises to 32 MB once a large
    array is freed) in its heaps, one per thread, for reuse: after a vocabulary is built
    from its sample, 676 MB of the process stayed resident that nothing used (measured at
    the paper's full size; 960 -> 285 MB after this call). Called after every chunk of
    pass 1 and after every tree; a no-op where the C library is not glibc.
    """
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


# ------------------------------------------------------------------------------- pass 1
def _describe(segmenter, descriptor, memory, keep, image):
    """(label map if ``keep`` else None, descriptors) of one image, through the cache."""
    if getattr(memory, "location", "") is None:
        labels, D = _described(segmenter, descriptor, image)
    else:
        labels, D = memory.cache(_described)(segmenter, descriptor, image)
    return (labels if keep else None), D


def _describe_frame(segmenter, descriptor, memory, keep, images, index):
    return _describe(segmenter, descriptor, memory, keep, images[index])


def _build_vocabulary(acp, vocabularies, images, name, keep, chunk, skip=frozenset()):
    """Pass 1 for one condition: its images described chunk by chunk into every
    vocabulary's training sample (``vocabularies``: one a member, each its own seed; the
    descriptors are computed once and shared; the images whose index is in ``skip`` are
    described, and kept, but left out of the samples), then their trees; returns the kept
    label maps and descriptors (or None)."""
    kept, samples = [] if keep else None, None
    with Progress(len(images), f"describe {name}", enabled=acp.verbose > 0) as bar:
        for c in range(0, len(images), chunk):
            part = acp._map_images(images[c:c + chunk], _describe, _describe_frame, (keep,),
                                   None)
            for i, (labels, D) in enumerate(part, start=c):
                if samples is None:  # the first image's descriptors set the dimensions
                    n_features = np.shape(D)[-1] if np.ndim(D) else 0
                    samples = [v._start(n_features) for v in vocabularies]
                D = vocabularies[0]._checked_block(D, f"{'X' if name == 'source' else 'y'}[{i}]")
                if i not in skip:
                    for sample in samples:
                        sample.add(D)
                if keep:
                    kept.append((labels, D))
            bar.update(len(part))
            part = labels = D = None  # the chunk's arrays are in the samples: let them go
            release_free_memory()
    for vocabulary, sample in zip(vocabularies, samples):
        vocabulary._build_from(sample)
    del samples, sample
    release_free_memory()
    return kept


# ------------------------------------------------------------------------------- pass 2
def _features(segmenter, descriptor, memory, image, kept):
    if kept is None:
        return features(segmenter, descriptor, memory, image)
    labels, D = kept
    return SuperpixelFeatures(Segmentation.from_labels(image, labels), D)


def _pair_sums(segmenter, descriptor, memory, trees, size, pairs):
    """Pass 2 for a few pairs ``(source image, its kept features or None, target image,
    ...)``: for every member (``trees``: its source and target quantisers), per image its
    words and patch sums (``size``: the two vocabularies' patch sides), per pair the
    aligned patch sums (the target image's patches over the source superpixels, by source
    word) and the pairs' co-occurrence counts. Every image's features and patches, and
    every pair's aligned patches, are computed once for all members (and summed by each
    member's words)."""
    sums = [[] for _ in trees]
    aligned = [[] for _ in trees]
    maps = [[] for _ in trees]
    for image_a, kept_a, image_b, kept_b in pairs:
        fa = _features(segmenter, descriptor, memory, image_a, kept_a)
        fb = _features(segmenter, descriptor, memory, image_b, kept_b)
        Da = np.ascontiguousarray(fa.descriptors, np.float32)
        Db = np.ascontiguousarray(fb.descriptors, np.float32)
        # every image's patches once, summed by every member's words; and the target
        # image under the source superpixels, as a source word patch is made
        terms = (patch_terms(fa.segmentation, size[0]), patch_terms(fb.segmentation, size[1]))
        terms_aligned = patch_terms(fa.segmentation, size[0], fb.segmentation.image)
        for m, member in enumerate(trees):
            pair = []
            for tree, t, f, D in ((member[0], terms[0], fa, Da), (member[1], terms[1], fb, Db)):
                words = tree._descend(D)
                sums[m].append((words, word_sums(t, words)))
                pair.append(WordMap(f.segmentation, words, tree.n_words_))
            aligned[m].append(word_sums(terms_aligned, pair[0].words))
            maps[m].append(pair)
    return [(sums[m], aligned[m], count_pairs(maps[m], t[0].n_words_, t[1].n_words_))
            for m, t in enumerate(trees)]


def _pair_sums_of_frames(segmenter, descriptor, memory, trees, size, src, dst, indices, kept):
    pairs = [(src[i], k[0], dst[i], k[1]) for i, k in zip(indices, kept)]
    return _pair_sums(segmenter, descriptor, memory, trees, size, pairs)


def _tasks(acp, src, dst, kept, trees, size, start, stop, per_task):
    """The pass-2 function and its tasks for pairs ``start:stop``, ``per_task`` pairs each;
    lazy sequences go to the workers as they are (the workers load the frames)."""
    args = (acp.segmenter_, acp.descriptor_, as_memory(acp.memory), trees, size)
    lazy = acp.n_jobs not in (None, 1) and all(
        getattr(s, "loads_cheaply_elsewhere", False) for s in (src, dst))
    tasks = []
    for a in range(start, stop, per_task):
        idx = range(a, min(a + per_task, stop))
        k = [(kept[0][i], kept[1][i]) if kept else (None, None) for i in idx]
        if lazy:
            tasks.append(args + (src, dst, list(idx), k))
        else:
            tasks.append(args + ([(src[i], ka, dst[i], kb) for i, (ka, kb) in zip(idx, k)],))
    return (_pair_sums_of_frames if lazy else _pair_sums), tasks


def fit_streaming(acp, src, dst, members, chunk, skip=frozenset()):
    """Fit every member's cloned vocabularies and dictionary (``members``: a list of
    ``(source vocabulary, target vocabulary, dictionary)``) from the checked, aligned
    collections ``src`` and ``dst`` in two passes (see the module's docstring); returns the
    fitted dictionaries and every member's aligned patch sums (a :class:`_PatchSums` of
    its source words). The images are described once for all members; the pairs whose
    index is in ``skip`` train no tree (``still_out_of="vocabularies"``) but are given
    words and counted as every pair is."""
    shapes = image_shapes(src)
    keep = 2 * 4 * sum(h * w for h, w, *_ in shapes) <= KEEP_BYTES
    kept_a = _build_vocabulary(acp, [m[0] for m in members], src, "source", keep, chunk, skip)
    kept_b = _build_vocabulary(acp, [m[1] for m in members], dst, "target", keep, chunk, skip)
    kept = (kept_a, kept_b) if keep else None
    # the workers quantise with the vocabulary stage's own n_jobs (None: one thread each),
    # not the one fit lent the vocabularies for building them (the predictor's: with
    # n_jobs=-1, every core in every threading or Dask worker), as a prediction's do
    stage = acp._stage("vocabulary")
    trees = [(quantiser(a, stage), quantiser(b, stage)) for a, b, _ in members]
    size = members[0][0].patch_size, members[0][1].patch_size
    patches = [[_PatchSums(a.n_words_, size[0]), _PatchSums(b.n_words_, size[1])]
               for a, b, _ in members]
    aligned = [_PatchSums(a.n_words_, size[0]) for a, _, _ in members]
    words = [[np.zeros(a.n_words_, np.int64), np.zeros(b.n_words_, np.int64)]
             for a, b, _ in members]
    counts = [[] for _ in members]
    h, w = shapes[0][:2]
    per_task = int(np.clip(_TASK_PIXELS // max(1, h * w), 1, 32))
    n_tasks = 2 * effective_n_jobs(acp.n_jobs)
    with Progress(len(src), "words, patches and counts", enabled=acp.verbose > 0) as bar:
        for c in range(0, len(src), per_task * n_tasks):
            stop = min(len(src), c + per_task * n_tasks)
            function, tasks = _tasks(acp, src, dst, kept, trees, size, c, stop, per_task)
            for task in parallel_map(function, tasks, acp.n_jobs):
                for m, (sums, aligned_sums, part) in enumerate(task):
                    for k, (image_words, image_sums) in enumerate(sums):
                        patches[m][k % 2].add(*image_sums)
                        words[m][k % 2] += np.bincount(image_words,
                                                       minlength=len(words[m][k % 2]))
                    for pair_sums in aligned_sums:
                        aligned[m].add(*pair_sums)
                    counts[m].append(part)
                    if len(counts[m]) >= 64:
                        counts[m] = [sum_counts(counts[m])]
            bar.update(stop - c)
    fitted = []
    for (voc_a, voc_b, dictionary), p, n, c in zip(members, patches, words, counts):
        voc_a._finish(n[0], p[0])
        voc_b._finish(n[1], p[1])
        fitted.append(dictionary._from_counts(sum_counts(c),
                                              source_centers=voc_a.cluster_centers_,
                                              target_centers=voc_b.cluster_centers_))
    return fitted, aligned
