"""The visual vocabulary: hierarchical k-means (a vocabulary tree) with word patches.

Reference section 6 and decisions 5 and 6: recursive k-means with branching factor
``b = round(n_words ** (1 / depth))`` to ``depth`` levels (a node with fewer points than
``b`` becomes a leaf early, so a vocabulary may have fewer than ``b ** depth`` words);
words are the leaves, numbered depth-first; a descriptor's word is found by greedy descent
(the nearest of ``b`` children at every level), for training and prediction alike. Every
word keeps a patch, the mean appearance of its superpixels (see :mod:`spacp.synthesis`).
"""

import numbers
from dataclasses import dataclass

import numpy as np
import numba
from joblib import effective_n_jobs
from numba import njit, prange
from scipy import sparse
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted

from ._progress import Progress
from ._validation import N_JOBS_CONSTRAINT, to_float_rgb, validate_descriptor_array
from .segmentation import Segmentation
from .synthesis import extract_patches

__all__ = ["HierarchicalVocabulary", "SuperpixelFeatures", "WordMap"]


@dataclass(frozen=True, eq=False)
class SuperpixelFeatures:
    """The descriptors of the superpixels of one image, with their segmentation.

    Attributes
    ----------
    segmentation : Segmentation
    descriptors : ndarray of float32, shape (n_segments, d)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp import SuperpixelSegmenter, SuperpixelDescriptor
    >>> from spacp.vocabulary import SuperpixelFeatures
    >>> seg = SuperpixelSegmenter(n_segments=6).transform(np.zeros((20, 30, 3)))
    >>> f = SuperpixelFeatures(seg, SuperpixelDescriptor().transform(seg))
    >>> f.descriptors.shape
    (6, 159)
    """

    segmentation: Segmentation
    descriptors: np.ndarray

    def __post_init__(self):
        d = np.asarray(self.descriptors)
        if d.ndim != 2 or d.shape[0] != self.segmentation.n_segments:
            raise ValueError(
                f"descriptors of shape {d.shape} do not fit a segmentation of "
                f"{self.segmentation.n_segments} superpixels"
            )


@dataclass(frozen=True, eq=False)
class WordMap:
    """The word of every superpixel of one image.

    Attributes
    ----------
    segmentation : Segmentation
    words : ndarray of int32, shape (n_segments,)
    n_words : int
        The size of the vocabulary the words come from.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.segmentation import Segmentation
    >>> from spacp.vocabulary import WordMap
    >>> seg = Segmentation.from_labels(np.zeros((2, 2)), np.array([[0, 1], [0, 1]]))
    >>> WordMap(seg, np.array([3, 5]), 8).image().tolist()
    [[3, 5], [3, 5]]
    """

    segmentation: Segmentation
    words: np.ndarray
    n_words: int

    def image(self):
        """The word of every pixel, ``(H, W)``."""
        return np.asarray(self.words)[self.segmentation.labels]

    def _repr_png_(self):
        """Every superpixel in its word's colour (the same colour for a word in every
        picture), with the superpixel boundaries: PNG bytes, as a notebook shows it."""
        from ._display import boundaries, encode_png, enlarge, word_colours

        rgb, labels = enlarge(word_colours(self.words)[self.segmentation.labels],
                              self.segmentation.labels)
        return encode_png(boundaries(rgb, labels, colour=(40, 40, 40)))


# ----------------------------------------------------------------------------- k-means
# Compiled with numba (benchmarks/bench_vocabulary.py): per-node Lloyd iterations in numpy
# spent most of their time in per-call overhead at the deep levels, and the descent must
# reach 1e6 descriptors/s. One distance function serves k-means and descent alike, so that
# greedy descent reproduces the training partition exactly.

_SAMPLE = 20000  # Lloyd iterations of a node run on at most this many of its points


@njit(cache=True, nogil=True, fastmath=True)
def _sqdist(X, i, C, c):
    d = np.float32(0.0)
    for j in range(X.shape[1]):
        t = X[i, j] - C[c, j]
        d += t * t
    return d


@njit(cache=True, nogil=True)
def _nearest(X, i, C, first, count):
    best = np.inf
    best_c = first
    for c in range(first, first + count):
        d = _sqdist(X, i, C, c)
        if d < best:
            best = d
            best_c = c
    return best_c, best


@njit(cache=True, nogil=True)
def _kmeanspp(X, k, uniforms, C):
    """k-means++ seeding of C (k, d) from X; uniforms: k random numbers in [0, 1)."""
    n = X.shape[0]
    C[0] = X[min(int(uniforms[0] * n), n - 1)]
    d2 = np.empty(n)
    for i in range(n):
        d2[i] = _sqdist(X, i, C, 0)
    for c in range(1, k):
        total = d2.sum()
        if total <= 0.0:
            pick = min(int(uniforms[c] * n), n - 1)
        else:
            target = uniforms[c] * total
            acc = 0.0
            pick = n - 1
            for i in range(n):
                acc += d2[i]
                if acc > target:
                    pick = i
                    break
        C[c] = X[pick]
        for i in range(n):
            d = _sqdist(X, i, C, c)
            if d < d2[i]:
                d2[i] = d


@njit(cache=True, nogil=True)
def _lloyd(X, C, max_iter, tol):
    n, dim = X.shape
    k = C.shape[0]
    labels = np.zeros(n, np.int64)
    dist = np.empty(n, np.float32)
    sums = np.zeros((k, dim))
    counts = np.zeros(k, np.int64)
    done = 0
    for _ in range(max_iter):
        done += 1
        sums[:] = 0.0
        counts[:] = 0
        for i in range(n):
            c, d = _nearest(X, i, C, 0, k)
            labels[i] = c
            dist[i] = d
            counts[c] += 1
            for j in range(dim):
                sums[c, j] += X[i, j]
        shift = 0.0
        for c in range(k):
            if counts[c] == 0:  # refill an empty cluster with the farthest point
                far = np.argmax(dist)
                dist[far] = 0.0
                for j in range(dim):
                    sums[c, j] = X[far, j]
                counts[c] = 1
            for j in range(dim):
                v = np.float32(sums[c, j] / counts[c])
                shift = max(shift, abs(v - C[c, j]))
                C[c, j] = v
        if shift <= tol:
            break
    return done


@njit(cache=True, nogil=True)
def _assign(X, C, labels):
    for i in range(X.shape[0]):
        labels[i], _ = _nearest(X, i, C, 0, C.shape[0])


def _kmeans(X, k, rng, max_iter, tol=1e-4):
    """k-means of X into at most k clusters; returns (centres, labels, iterations), the
    labels being the nearest final centre of every point (empty clusters dropped)."""
    sample = X if len(X) <= _SAMPLE else X[np.sort(rng.choice(len(X), _SAMPLE, replace=False))]
    C = np.empty((k, X.shape[1]), np.float32)
    _kmeanspp(sample, k, rng.random(k), C)
    iterations = _lloyd(sample, C, max_iter, tol)
    labels = np.empty(len(X), np.int64)
    _assign(X, C, labels)
    used = np.unique(labels)
    remap = np.full(k, -1)
    remap[used] = np.arange(len(used))
    return C[used], remap[labels], iterations


@njit(cache=True, nogil=True)
def _descend(X, centres, first_child, n_children, leaf_word, out):
    """Greedy descent; returns how many descriptors met no finite distance (NaN or inf),
    so that validating the input costs no extra pass over it."""
    bad = 0
    for i in range(X.shape[0]):
        node = 0
        while n_children[node] > 0:
            node, d = _nearest(X, i, centres, first_child[node], n_children[node])
            if not np.isfinite(d):
                bad += 1
                break
        out[i] = leaf_word[node]
    return bad


@njit(cache=True, nogil=True, parallel=True)
def _descend_threads(X, centres, first_child, n_children, leaf_word, out):
    """The same descent with numba's threads (for n_jobs > 1): it scales better than
    joblib threads over chunks (1.11 M against 0.87 M descriptors/s on 2 cores). The loop
    body repeats ``_descend``'s on purpose: factored into a shared helper returning a
    tuple, it measured 5-8% slower in an A/B run."""
    bad = 0
    for i in prange(X.shape[0]):
        node = 0
        while n_children[node] > 0:
            node, d = _nearest(X, i, centres, first_child[node], n_children[node])
            if not np.isfinite(d):
                bad += 1
                break
        out[i] = leaf_word[node]
    return bad


class HierarchicalVocabulary(TransformerMixin, BaseEstimator):
    """A vocabulary tree of superpixel descriptors, with a patch per word.

    Parameters
    ----------
    n_words : int, default=10000
        Words wanted; the tree has branching ``round(n_words ** (1 / depth))`` (at least 2
        when ``n_words > 1``, so that few words at a large depth use fewer levels) and is built
        breadth-first, a node staying a leaf when splitting it would exceed ``n_words``
        leaves, so ``n_words_ <= n_words`` (equal for perfect powers such as 81, 256, 625,
        4096, 10000 with enough data).
    depth : int, default=4
    patch_size : int, default=16
        Side P of the word patches, from 1 to 128 (the patches take
        ``n_words * P * P * 12`` bytes: 10,000 words of 128 x 128 are 2 GB).
    max_iter : int, default=20
        Lloyd iterations per node.
    random_state : int, RandomState or None
        Seeds every node's k-means (each node gets its own stream, so the tree does not
        depend on the order or parallelism of the work).
    n_jobs : int or None
        Threads for quantisation (numba's; -1 for all cores).
    verbose : int, default=0
        Progress on stderr when > 0.

    Attributes
    ----------
    n_words_ : int
    branching_ : int
    n_iter_ : int
        The most Lloyd iterations any node of the tree ran (at most ``max_iter``).
    n_features_in_ : int
        Descriptor dimensions seen in ``fit``.
    cluster_centers_ : ndarray of float32, shape (n_words_, d)
        The leaves, in word order (depth-first).
    node_centers_, node_first_child_, node_n_children_, node_word_ : ndarrays
        The tree: every node's centre, the index of its first child (children are
        contiguous), its number of children (0 for a leaf) and its word (-1 inside).
    word_counts_ : ndarray of int64, shape (n_words_,)
        Training descriptors per word.
    labels_ : ndarray of int32, shape (n_descriptors,)
        The word of every training descriptor (as ``predict`` gives it), in input order.
    word_patches_ : ndarray of float32, shape (n_words_, P, P, 3) or None
        Mean appearance of every word (RGB in [0, 1]); None when fitted on a plain array.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp import HierarchicalVocabulary
    >>> X = np.random.default_rng(0).random((2000, 8)).astype(np.float32)
    >>> voc = HierarchicalVocabulary(n_words=81, random_state=0).fit(X)
    >>> voc.branching_, voc.n_words_ <= 81, voc.predict(X[:5]).shape
    (3, True, (5,))
    """

    _parameter_constraints = {
        "n_words": [Interval(numbers.Integral, 1, None, closed="left")],
        "depth": [Interval(numbers.Integral, 1, None, closed="left")],
        # 128: 10,000 words of 128 x 128 RGB float32 patches are already 2 GB
        "patch_size": [Interval(numbers.Integral, 1, 128, closed="both")],
        "max_iter": [Interval(numbers.Integral, 1, None, closed="left")],
        "random_state": ["random_state"],
        "n_jobs": N_JOBS_CONSTRAINT,
        "verbose": ["verbose"],
    }

    def __init__(self, n_words=10000, depth=4, patch_size=16, max_iter=20, random_state=None,
                 n_jobs=None, verbose=0):
        self.n_words = n_words
        self.depth = depth
        self.patch_size = patch_size
        self.max_iter = max_iter
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.verbose = verbose

    # ------------------------------------------------------------------ input handling
    @staticmethod
    def _check_magnitude(D, name):
        """Finite values too large for float32 squared distances (which would overflow to
        inf inside the kernels) fail here, naming the limit."""
        if D.size == 0 or D.dtype.kind != "f":
            return
        top = float(np.max(np.abs(D)))  # NaN or inf: left to the finiteness checks
        limit = float(np.sqrt(np.finfo(np.float32).max / max(1, D.shape[1]))) / 2
        if np.isfinite(top) and top > limit:
            raise ValueError(f"{name} has descriptor values up to {top:.3g}; the vocabulary "
                             f"computes float32 squared distances, which need |value| < "
                             f"{limit:.3g} for {D.shape[1]} dimensions (rescale them)")

    def _split(self, X, *, reset, check_finite=True, name="X"):
        """(descriptor matrix as float32, list of SuperpixelFeatures or None). Arrays go
        through scikit-learn's validation (``reset``: fit sets ``n_features_in_``, the
        rest check it); lists of SuperpixelFeatures are checked here the same way."""
        if isinstance(X, SuperpixelFeatures):
            X = [X]
        if isinstance(X, (list, tuple)) and (not X or isinstance(X[0], SuperpixelFeatures)):
            features = list(X)
            if not features:
                raise ValueError(f"{name} is empty")
            for i, f in enumerate(features):
                if not isinstance(f, SuperpixelFeatures):
                    raise ValueError(f"{name}[{i}] is a {type(f).__name__}, not "
                                     "SuperpixelFeatures")
            D = np.concatenate([np.asarray(f.descriptors, np.float32) for f in features])
            if check_finite and not np.isfinite(D).all():
                raise ValueError(f"{name} has NaN or inf descriptors")
            if reset:
                self.n_features_in_ = D.shape[1]
            elif D.shape[1] != self.n_features_in_:
                raise ValueError(f"{name} has {D.shape[1]} descriptor dimensions, the "
                                 f"vocabulary was fitted on {self.n_features_in_}")
        else:
            features = None
            D = validate_descriptor_array(self, X, reset=reset, finite=check_finite)
        self._check_magnitude(D, name)
        return np.ascontiguousarray(D, dtype=np.float32), features

    # ---------------------------------------------------------------------------- fit
    def fit(self, X, y=None):
        """Build the tree from descriptors; with segmentations, also the word patches.

        Parameters
        ----------
        X : list of SuperpixelFeatures, or ndarray of shape (n, d)
        y : ignored

        Returns
        -------
        self

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary
        >>> X = np.random.default_rng(1).random((500, 4)).astype(np.float32)
        >>> HierarchicalVocabulary(n_words=16, depth=2, random_state=0).fit(X).n_words_
        16
        """
        self._validate_params()
        D, features = self._split(X, reset=True)
        self._build_tree(D)
        words = self._descend(D)
        self.labels_ = words
        self.word_counts_ = np.bincount(words, minlength=self.n_words_).astype(np.int64)
        self.word_patches_ = None
        if features is not None:
            self.word_patches_ = self._accumulate_patches(features, words)
        return self

    def _build_tree(self, D):
        # at least 2 while more than one word is asked (n_words 2..5 at depth 4 round to
        # 1): the n_words limit below then stops the splits, so fewer levels are used
        b = max(2 if self.n_words > 1 else 1, int(round(self.n_words ** (1.0 / self.depth))))
        self.branching_ = b
        base = check_random_state(self.random_state).randint(0, 2**31 - 1)
        # breadth-first: nodes of one level are built together, children stored contiguously
        centres = [D.mean(axis=0).astype(np.float32)]
        first_child = [0]
        n_children = [0]
        level = [(0, np.arange(len(D)))]  # (node id, indices of its points)
        n_leaves = 1
        n_iter = 0
        with Progress(self.depth, "vocabulary", enabled=self.verbose > 0) as bar:
            for _ in range(self.depth):
                next_level = []
                for node, idx in level:
                    if len(idx) < b or b < 2:
                        continue  # a leaf
                    rng = np.random.default_rng([base, node])
                    c, labels, iterations = _kmeans(D[idx], b, rng, self.max_iter)
                    n_iter = max(n_iter, iterations)
                    if len(c) < 2 or n_leaves + len(c) - 1 > self.n_words:
                        continue  # all points alike, or more words than asked: a leaf
                    n_leaves += len(c) - 1
                    first_child[node] = len(centres)
                    n_children[node] = len(c)
                    order = np.argsort(labels, kind="stable")
                    bounds = np.searchsorted(labels[order], np.arange(len(c) + 1))
                    for j in range(len(c)):
                        child = len(centres)
                        centres.append(c[j])
                        first_child.append(0)
                        n_children.append(0)
                        next_level.append((child, idx[order[bounds[j]:bounds[j + 1]]]))
                level = next_level
                bar.update()
        self.n_iter_ = n_iter
        self.node_centers_ = np.asarray(centres, np.float32)
        self.node_first_child_ = np.asarray(first_child, np.int64)
        self.node_n_children_ = np.asarray(n_children, np.int64)
        # words: the leaves, numbered depth-first
        word = np.full(len(centres), -1, np.int32)
        stack, n_words = [0], 0
        while stack:
            node = stack.pop()
            if self.node_n_children_[node] == 0:
                word[node] = n_words
                n_words += 1
            else:
                f, n = self.node_first_child_[node], self.node_n_children_[node]
                stack.extend(range(f + n - 1, f - 1, -1))
        self.node_word_ = word
        self.n_words_ = n_words
        leaves = np.flatnonzero(word >= 0)
        self.cluster_centers_ = self.node_centers_[leaves[np.argsort(word[leaves])]]

    def _descend(self, D):
        out = np.empty(len(D), np.int32)
        args = (self.node_centers_, self.node_first_child_, self.node_n_children_, self.node_word_)
        threads = 1 if self.n_jobs in (None, 1) else min(effective_n_jobs(self.n_jobs),
                                                         numba.config.NUMBA_NUM_THREADS)
        if threads <= 1 or len(D) < 10000:
            bad = _descend(D, *args, out)
        else:
            previous = numba.get_num_threads()
            numba.set_num_threads(threads)
            try:
                bad = _descend_threads(D, *args, out)
            finally:
                numba.set_num_threads(previous)
        if bad:
            raise ValueError(f"X has NaN or inf descriptors ({bad} of {len(D)})")
        return out

    def _accumulate_patches(self, features, words):
        p = self.patch_size
        total = np.zeros((self.n_words_, p * p * 3))
        weight = np.zeros((self.n_words_, p * p))
        offset = 0
        with Progress(len(features), "word patches", enabled=self.verbose > 0) as bar:
            for f in features:
                seg = f.segmentation
                n = seg.n_segments
                w_img = words[offset:offset + n]
                offset += n
                patches, masks = extract_patches(to_float_rgb(seg.image), seg, p)
                onehot = sparse.csr_matrix(
                    (np.ones(n), (w_img, np.arange(n))), shape=(self.n_words_, n))
                masks = masks.reshape(n, p * p)
                weighted = (patches.reshape(n, p * p, 3) * masks[:, :, None]).reshape(n, -1)
                total += onehot @ weighted
                weight += onehot @ masks
                bar.update()
        w = np.repeat(weight, 3, axis=1)
        patches = np.where(w > 0, total / np.maximum(w, 1e-12), 0.0)
        # a patch pixel no superpixel of the word covered takes the word's mean colour
        mean = total.reshape(-1, p * p, 3).sum(1) / np.maximum(weight.sum(1), 1e-12)[:, None]
        patches = patches.reshape(-1, p * p, 3)
        empty = weight == 0
        patches[empty] = np.broadcast_to(mean[:, None, :], patches.shape)[empty]
        return patches.reshape(-1, p, p, 3).astype(np.float32)

    # ----------------------------------------------------------------------- predict
    def predict(self, X):
        """The word of every descriptor (greedy descent).

        Parameters
        ----------
        X : ndarray of shape (n, d), SuperpixelFeatures or list of SuperpixelFeatures

        Returns
        -------
        ndarray of int32 of shape (n,), or a list of them (one per image)

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary
        >>> X = np.random.default_rng(2).random((300, 3)).astype(np.float32)
        >>> voc = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(X)
        >>> voc.predict(voc.cluster_centers_).tolist() == list(range(voc.n_words_))
        True
        """
        check_is_fitted(self, "node_centers_")
        single = isinstance(X, SuperpixelFeatures)
        D, features = self._split(X, reset=False, check_finite=False)  # the descent checks
        words = self._descend(D)
        if features is None:
            return words
        bounds = np.cumsum([0] + [f.segmentation.n_segments for f in features])
        out = [words[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        return out[0] if single else out

    def word_maps(self, features, words):
        """The :class:`WordMap` of every image from its features and the concatenated words.

        Parameters
        ----------
        features : list of SuperpixelFeatures
        words : ndarray of int, shape (total superpixels,)
            E.g. ``labels_`` after ``fit(features)``.

        Returns
        -------
        list of WordMap

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary, SuperpixelSegmenter, SuperpixelDescriptor
        >>> from spacp.vocabulary import SuperpixelFeatures
        >>> seg = SuperpixelSegmenter(n_segments=10).transform(np.random.default_rng(0).random((30, 40, 3)))
        >>> f = [SuperpixelFeatures(seg, SuperpixelDescriptor().transform(seg))]
        >>> voc = HierarchicalVocabulary(n_words=4, depth=2, random_state=0).fit(f)
        >>> voc.word_maps(f, voc.labels_)[0].words.tolist() == voc.predict(f[0]).tolist()
        True
        """
        bounds = np.cumsum([0] + [f.segmentation.n_segments for f in features])
        if bounds[-1] != len(words):
            raise ValueError(f"{len(words)} words for {bounds[-1]} superpixels")
        return [WordMap(f.segmentation, words[a:b], self.n_words_)
                for f, a, b in zip(features, bounds[:-1], bounds[1:])]

    def transform(self, X):
        """The :class:`WordMap` of every image (or the words of a plain descriptor array).

        Parameters
        ----------
        X : SuperpixelFeatures, list of SuperpixelFeatures, or ndarray of shape (n, d)

        Returns
        -------
        WordMap, list of WordMap, or ndarray of int32

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary, SuperpixelSegmenter, SuperpixelDescriptor
        >>> from spacp.vocabulary import SuperpixelFeatures
        >>> image = np.random.default_rng(0).random((30, 40, 3))
        >>> seg = SuperpixelSegmenter(n_segments=20).transform(image)
        >>> f = SuperpixelFeatures(seg, SuperpixelDescriptor().transform(seg))
        >>> voc = HierarchicalVocabulary(n_words=4, depth=2, random_state=0).fit([f])
        >>> voc.transform(f).image().shape
        (30, 40)
        """
        if not isinstance(X, (SuperpixelFeatures, list, tuple)) or (
                isinstance(X, (list, tuple)) and X and not isinstance(X[0], SuperpixelFeatures)):
            return self.predict(X)
        single = isinstance(X, SuperpixelFeatures)
        features = [X] if single else list(X)
        words = self.predict(features)  # checks the descriptors too
        maps = self.word_maps(features, np.concatenate(words))
        return maps[0] if single else maps

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        # 2-D arrays of descriptors, as KMeans takes them (and lists of SuperpixelFeatures)
        tags.input_tags.two_d_array = True
        # transform gives word indices (int32), not features in the input's float dtype
        tags.transformer_tags.preserves_dtype = []
        return tags
