"""The visual vocabulary: hierarchical k-means (a vocabulary tree) with word patches.

Reference section 6 and decisions 5 and 6: recursive k-means with branching factor
``b = round(n_words ** (1 / depth))`` to ``depth`` levels (a node with fewer points than
``b`` becomes a leaf early, so a vocabulary may have fewer than ``b ** depth`` words);
words are the leaves, numbered depth-first; a descriptor's word is found by greedy descent
(the nearest of ``b`` children at every level), for training and prediction alike. Every
word keeps a patch, the mean appearance of its superpixels (see :mod:`spacp.synthesis`).
"""

import copy
import itertools
import numbers
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy import sparse
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import StrOptions
from sklearn.utils.validation import check_is_fitted

from ._kmeans import descend, kmeans, permute_rows
from ._model_format import Array, Derived, Scalar, params_before
from ._parallel import blas_threads, n_threads
from ._pixels import to_float_rgb
from ._progress import Progress
from ._validation import (
    N_JOBS_CONSTRAINT,
    RANDOM_STATE_CONSTRAINT,
    IntInterval,
    RealInterval,
    check_segmentation,
    patches_in_unit_range,
    validate_descriptor_array,
)
from .synthesis import _extract_patches
from .types import SuperpixelFeatures, WordMap

__all__ = ["HierarchicalVocabulary", "SuperpixelFeatures", "WordMap"]

AUTO_MAX_WORDS = 10000  # n_words="auto" makes at most the paper's 10,000 words


class HierarchicalVocabulary(TransformerMixin, BaseEstimator):
    """A vocabulary tree of superpixel descriptors, with a patch per word.

    Parameters
    ----------
    n_words : int or "auto", default=10000
        Words wanted; the tree has branching ``round(n_words ** (1 / depth))`` (at least 2
        when ``n_words > 1``, so that few words at a large depth use fewer levels) and is built
        breadth-first, a node staying a leaf when splitting it would exceed ``n_words``
        leaves, so ``n_words_ <= n_words`` (equal for perfect powers such as 81, 256, 625,
        4096, 10000 with enough data). Fewer descriptors than the branching are refused
        (the root could not be split: one word). ``"auto"``: as many as the training descriptors
        hold, ``descriptors_per_word`` a word: ``min(b ** depth, 10000)`` words for the
        largest ``b`` (at least 2) with ``b ** depth * descriptors_per_word <= n``, ``n``
        counting every descriptor ``fit`` is offered (those ``max_samples`` leaves out of
        the tree included). It is the paper's ratio (about 900,000 descriptors for 10,000
        words) applied to the descriptors the tree is given, so that training pairs left
        out (``AppearanceChangePredictor(still_threshold=...)``) take their words with
        them. The tree is built for that many as for an int (``n_words_``, the words made,
        can be fewer). ``b`` is at least 2, so fewer than ``2 ** depth *
        descriptors_per_word`` descriptors still ask ``2 ** depth`` words, and from depth
        14 on (``2 ** 14 > 10000``) ``"auto"`` asks 10,000 whatever the descriptors.
    depth : int, default=4
        Levels of the tree, from 1 to 64 (the tree stops early when no node is left to
        split).
    descriptors_per_word : float, default=90
        Training descriptors a word for ``n_words="auto"`` (unused otherwise).
    patch_size : int, default=16
        Side P of the word patches, from 1 to 128 (the patches take
        ``n_words * P * P * 12`` bytes: 10,000 words of 128 x 128 are 2 GB).
    max_iter : int, default=20
        Lloyd iterations per node, from 1 to 10,000.
    max_samples : int or None, default=1000000
        The tree is built from at most this many descriptors, a uniform sample without
        replacement drawn with ``random_state`` (as FLANN-style vocabulary trees are
        trained); every descriptor still gets its word, its count and its share of the word
        patches. At or below it (and with None) every descriptor trains the tree, and the
        result is the same as without a cap.
    random_state : int, RandomState or None
        Seeds every node's k-means (each node gets its own stream, so the tree does not
        depend on the order or parallelism of the work).
    n_jobs : int or None
        Threads for building the tree (the nodes of a level in parallel), for
        quantisation (numba's) and for :meth:`kneighbors`' matrix products (BLAS's);
        -1 for all cores. The result does not depend on it.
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
    n_samples_fit_ : int
        Descriptors the tree was built from (``min(n, max_samples)``).
    cluster_centers_ : ndarray of float32, shape (``n_words_``, d)
        The leaves, in word order (depth-first).
    node_centers_, node_first_child_, node_n_children_, node_word_ : ndarrays
        The tree: every node's centre, the index of its first child (children are
        contiguous), its number of children (0 for a leaf) and its word (-1 inside).
    word_counts_ : ndarray of int64, shape (``n_words_``,)
        Training descriptors per word. (The training descriptors' own words are training-time
        state and are not kept: :meth:`fit_transform` returns them.)
    word_patches_ : ndarray of float32, shape (``n_words_``, P, P, 3) or None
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
        "n_words": [IntInterval(1, None, closed="left"), StrOptions({"auto"})],
        # 64: a binary tree that deep has 2**64 leaves, past any memory
        "depth": [IntInterval(1, 64, closed="both")],
        "descriptors_per_word": [RealInterval(0, None, closed="neither")],
        # 128: 10,000 words of 128 x 128 RGB float32 patches are already 2 GB
        "patch_size": [IntInterval(1, 128, closed="both")],
        # 10,000: the compiled k-means counts in int64, and a node converges in tens
        "max_iter": [IntInterval(1, 10_000, closed="both")],
        "max_samples": [IntInterval(1, None, closed="left"), None],
        "random_state": RANDOM_STATE_CONSTRAINT,
        "n_jobs": N_JOBS_CONSTRAINT,
        "verbose": ["verbose"],
    }

    # constraints fit has narrowed since files were written: files keep loading (their
    # values mattered only to their fit; fitting again refuses them)
    _spacp_constraints_before = {"depth": [IntInterval(1, None, closed="left")],
                                 "max_iter": [IntInterval(1, None, closed="left")],
                                 "random_state": ["random_state"]}

    # parameters added after model format 1's first files, with the value those files
    # were fitted with (persistence fills them in when a file does not hold them)
    _spacp_params_before = {"descriptors_per_word": 90.0}  # unused by their int n_words

    # the fitted state in a model file (docs/model-format.md): the tree breadth-first,
    # children contiguous, words the leaves numbered depth-first
    _spacp_state = {
        "n_features_in_": Scalar("int", 1),
        "n_samples_fit_": Scalar("int", 1),
        "branching_": Scalar("int", 1),
        "n_iter_": Scalar("int", 0),
        "n_words_": Scalar("int", 1),
        "node_centers_": Array("float32", ("n_nodes", "n_features_in_")),
        "node_first_child_": Array("int64", ("n_nodes",), 0, "n_nodes"),
        "node_n_children_": Array("int64", ("n_nodes",), 0, "n_nodes"),
        "node_word_": Array("int32", ("n_nodes",), -1, "n_words_"),
        "cluster_centers_": Derived("_leaf_centers"),  # the leaves' node_centers_
        "word_counts_": Array("int64", ("n_words_",), 0),
        "word_patches_": Array("float32", ("n_words_", "patch_size", "patch_size", 3),
                               optional=True),
    }

    def _spacp_check_state(self):
        """The invariants the descent kernel relies on, for a loaded model file: every
        inner node's children come after it, inside the node table, and every node but the
        root is the child of exactly one node; the leaves, and only they, carry the words
        0..n_words_-1; the word centres are the leaves' centres."""
        first, count, word = self.node_first_child_, self.node_n_children_, self.node_word_
        n = len(first)
        inner = np.flatnonzero(count > 0)
        if np.any(first[inner] <= inner) or np.any(first[inner] + count[inner] > n):
            raise ValueError("node_first_child_ and node_n_children_ do not describe a tree "
                             "(a node's children must follow it inside the node table)")
        if int(count[inner].sum()) != n - 1:
            raise ValueError("the tree's child ranges do not cover every node but the root "
                             "exactly once")
        starts = np.repeat(first[inner] - np.cumsum(count[inner]) + count[inner],
                           count[inner])
        children = starts + np.arange(int(count[inner].sum()))
        if not np.array_equal(np.sort(children), np.arange(1, n)):
            raise ValueError("the tree's child ranges do not cover every node but the root "
                             "exactly once")
        leaves = np.flatnonzero(count == 0)
        if np.any(word[inner] != -1) or not np.array_equal(np.sort(word[leaves]),
                                                             np.arange(self.n_words_)):
            raise ValueError(f"node_word_ must number the {len(leaves)} leaves 0..n_words_-1 "
                             f"(n_words_={self.n_words_}) and be -1 inside")
        if not _finite(self.node_centers_):
            raise ValueError("node_centers_ holds NaN or inf")
        # the limit fit holds its descriptors to (past it the float32 squared distances to
        # the centres overflow, and every clean descriptor would be called inf), with the
        # few float32 roundings by which a mean of descriptors at the limit can pass it
        self._check_magnitude(np.asarray(self.node_centers_), "node_centers_",
                              slack=1 + 2.0**-20)
        if self.word_patches_ is not None and not patches_in_unit_range(self.word_patches_):
            raise ValueError("word_patches_ holds NaN, inf or values outside [0, 1] (a word "
                             "patch is a mean of pixels in [0, 1])")

    def _leaf_centers(self):
        """The centres of the leaves in word order (``cluster_centers_``)."""
        word = self.node_word_
        leaves = np.flatnonzero(word >= 0)
        return self.node_centers_[leaves[np.argsort(word[leaves])]]

    def __init__(self, n_words=10000, depth=4, patch_size=16, max_iter=20, random_state=None,
                 n_jobs=None, verbose=0, max_samples=1_000_000, descriptors_per_word=90.0):
        self.n_words = n_words
        self.depth = depth
        self.descriptors_per_word = descriptors_per_word
        self.patch_size = patch_size
        self.max_iter = max_iter
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.verbose = verbose
        self.max_samples = max_samples

    def __setstate__(self, state):
        # a pickle written before a parameter existed (spacp 0.1's, which load(...,
        # trust_pickle=True) and spacp convert read): the value that gives its behaviour,
        # as the model format fills it in
        super().__setstate__({**state, **params_before(type(self), state)})

    # ------------------------------------------------------------------ input handling
    @staticmethod
    def _check_magnitude(D, name, slack=1.0):
        """Finite values too large for float32 squared distances (which would overflow to
        inf inside the kernels) fail here, naming the limit (times ``slack``)."""
        if D.size == 0 or D.dtype.kind != "f":
            return
        top = float(np.max(np.abs(D)))  # NaN or inf: left to the finiteness checks
        limit = float(np.sqrt(np.finfo(np.float32).max / max(1, D.shape[1]))) / 2 * slack
        if np.isfinite(top) and top > limit:
            digits = 3 if top > 1.001 * limit else 8  # two numbers that read apart
            raise ValueError(f"{name} has descriptor values up to {top:.{digits}g}; the "
                             f"vocabulary computes float32 squared distances, which need "
                             f"|value| <= {limit:.{digits}g} for {D.shape[1]} dimensions "
                             "(rescale them)")

    def _split(self, X, *, reset, check_finite=True, name="X"):
        """(descriptor matrix as float32, list of SuperpixelFeatures or None). Arrays go
        through scikit-learn's validation (``reset``: fit sets ``n_features_in_``, the
        rest check it); lists of SuperpixelFeatures are checked here the same way."""
        if isinstance(X, SuperpixelFeatures):
            X = [X]
        if isinstance(X, (Iterator, set, str, bytes)):  # (a generator: read once)
            raise ValueError(f"{name} is a {type(X).__name__}; pass a list of "
                             "SuperpixelFeatures or an (n, d) array of descriptors")
        if isinstance(X, (list, tuple)) and X and all(isinstance(f, np.ndarray) and f.ndim == 2
                                                       for f in X):
            raise ValueError(f"{name} is a list of {len(X)} descriptor arrays (as "
                             "SuperpixelDescriptor.transform returns, one an image): pass "
                             "one (n, d) array (np.concatenate(X)) for the words alone, or a "
                             "list of SuperpixelFeatures (segmentation and descriptors) for "
                             "the word patches too")
        if isinstance(X, (list, tuple)) and (
                not X or any(isinstance(f, SuperpixelFeatures) for f in X)):
            features = list(X)
            if not features:
                raise ValueError(f"{name} is empty")
            for i, f in enumerate(features):
                if not isinstance(f, SuperpixelFeatures):
                    raise ValueError(f"{name}[{i}] is a {type(f).__name__}, not "
                                     "SuperpixelFeatures")
                if reset:  # fit cuts the word patches from the images: a hand-made
                    check_segmentation(f.segmentation, i)  # segmentation's is unchecked
            blocks = [np.asarray(f.descriptors, np.float32) for f in features]
            for i, b in enumerate(blocks):
                if b.ndim != 2 or b.shape[1] != blocks[0].shape[1]:
                    raise ValueError(f"{name}[{i}] has descriptors of shape {b.shape}, "
                                     f"{name}[0] of {blocks[0].shape}: every image's must be "
                                     "(superpixels, the same dimensions)")
            D = np.concatenate(blocks)
            if reset:
                self.n_features_in_ = D.shape[1]
            return self._checked_block(D, name, check_finite), features
        D = validate_descriptor_array(self, X, reset=reset, finite=check_finite)
        if check_finite:  # predict leaves both checks to the descent, which finds them free
            self._check_magnitude(D, name)
        return np.ascontiguousarray(D, dtype=np.float32), None

    def _checked_block(self, D, name, check_finite=True):
        """Descriptors of superpixels (one image's, or several images' concatenated) as
        float32, checked as fit and predict need them: 2-D, ``n_features_in_`` columns and,
        with ``check_finite``, finite and small enough for float32 squared distances (a fit
        streamed image by image checks each image here, naming it)."""
        D = np.ascontiguousarray(D, dtype=np.float32)
        if D.ndim != 2:
            raise ValueError(f"{name} has descriptors of shape {D.shape}; expected "
                             "(superpixels, dimensions)")
        if D.shape[1] != self.n_features_in_:
            raise ValueError(f"{name} has {D.shape[1]} descriptor dimensions, the "
                             f"vocabulary has {self.n_features_in_}")
        if check_finite:
            if not np.isfinite(D).all():
                raise ValueError(f"{name} has NaN or inf descriptors")
            self._check_magnitude(D, name)
        return D

    # ---------------------------------------------------------------------------- fit
    @_fit_context(prefer_skip_nested_validation=True)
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
        self._fit(X)
        return self

    @_fit_context(prefer_skip_nested_validation=True)
    def fit_transform(self, X, y=None):
        """Fit, and return the training superpixels' words (as :meth:`transform` would).

        The words come from the descent that ``fit`` does anyway, so this costs nothing on
        top of ``fit``; it is how a caller (the predictor, to count the translations) gets
        the training words.

        Parameters
        ----------
        X : SuperpixelFeatures, list of SuperpixelFeatures, or ndarray of shape (n, d)
        y : ignored

        Returns
        -------
        WordMap, list of WordMap, or ndarray of int32

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary
        >>> X = np.random.default_rng(1).random((500, 4)).astype(np.float32)
        >>> voc = HierarchicalVocabulary(n_words=16, depth=2, random_state=0)
        >>> bool((voc.fit_transform(X) == voc.predict(X)).all())
        True
        """
        words, features = self._fit(X)
        if features is None:
            return words
        maps = self.word_maps(features, words)
        return maps[0] if isinstance(X, SuperpixelFeatures) else maps

    def _fit(self, X):
        D, features = self._split(X, reset=True)
        sample = _TrainingSample(self.max_samples, self._seed())
        if features is None:
            sample.add(D)
        else:
            for f in features:
                sample.add(np.asarray(f.descriptors, np.float32))
        self._build_from(sample)
        words = self._descend(D)
        patches = None if features is None else _PatchSums(self.n_words_, self.patch_size)
        if patches is not None:
            with Progress(len(features), "word patches", enabled=self.verbose > 0) as bar:
                offset = 0
                for f in features:
                    n = f.segmentation.n_segments
                    patches.add(*image_patch_sums(f.segmentation, words[offset:offset + n],
                                                  self.patch_size))
                    offset += n
                    bar.update()
        self._finish(np.bincount(words, minlength=self.n_words_), patches)
        return words, features

    def _seed(self):
        """The base seed of the sample and of every node's k-means."""
        return check_random_state(self.random_state).randint(0, 2**31 - 1)

    @_fit_context(prefer_skip_nested_validation=True)
    def _start(self, n_features):
        """Package-internal, for a fit streamed image by image (the predictor's): the
        parameters checked, and the :class:`_TrainingSample` to offer every image's
        descriptors to, in order, before :meth:`_build_from`."""
        self.n_features_in_ = n_features
        return _TrainingSample(self.max_samples, self._seed())

    def _build_from(self, sample):
        """The tree from a complete :class:`_TrainingSample`."""
        D, n_total = sample.descriptors()
        self.n_samples_fit_ = len(D)
        self._build_tree(D, sample.base, n_total)

    def _finish(self, word_counts, patch_sums):
        """Package-internal: the word counts and the word patches of a fit (the training
        descriptors' words counted, and a :class:`_PatchSums` or None)."""
        self.word_counts_ = np.asarray(word_counts, np.int64)
        self.word_patches_ = None if patch_sums is None else patch_sums.patches()

    def _words_for(self, n_total):
        """The words the tree is built for: ``n_words``, or for ``"auto"`` the largest
        ``b ** depth`` (``b`` at least 2, at most 10,000 words) holding
        ``descriptors_per_word`` of the ``n_total`` descriptors a word."""
        if self.n_words != "auto":
            return self.n_words
        # in Python ints: a numpy depth's b ** depth wrapped (2 ** np.int64(64) is 0)
        depth = int(self.depth)
        if 2 ** min(depth, 64) >= AUTO_MAX_WORDS:  # depth 14 on: b = 2 is already more
            return AUTO_MAX_WORDS
        # at most 1e15 descriptors a word's worth: beyond it (an inf quotient of a ratio
        # as small as 5e-324 included) every depth up to 13 holds the 10,000 words
        held = min(n_total / float(self.descriptors_per_word), 1e15)
        b = max(2, int(np.floor(held ** (1.0 / depth) + 1e-9)))
        return min(b ** depth, AUTO_MAX_WORDS)

    def _build_tree(self, D, base, n_total):
        n_words = self._words_for(n_total)
        # at least 2 while more than one word is asked (n_words 2..5 at depth 4 round to
        # 1): the n_words limit below then stops the splits, so fewer levels are used
        b = max(2 if n_words > 1 else 1, int(round(n_words ** (1.0 / self.depth))))
        if len(D) < b:  # the root would stay a leaf: one word, whatever was asked
            n = f"{len(D):,} descriptors (n_samples={len(D)}" + (
                ")" if len(D) == n_total else f", a max_samples={self.max_samples:,} sample)")
            raise ValueError(f"n_words={self.n_words} at depth={self.depth} splits every node "
                             f"into {b:,}, but the tree is built from {n}: not even the root "
                             f"can be split, and the vocabulary would be one word; ask for "
                             f"fewer words or a greater depth")
        self.branching_ = b
        # breadth-first: nodes of one level are built together, children stored contiguously
        centres = [D.mean(axis=0).astype(np.float32)]
        first_child = [0]
        n_children = [0]
        level = [(0, np.arange(len(D)))]  # (node id, indices of its points)
        n_leaves = 1
        n_iter = 0
        what = f"vocabulary ({len(D):,} descriptors"
        what += ")" if len(D) == n_total else f" of {n_total:,}, max_samples={self.max_samples:,})"
        with Progress(self.depth, what, enabled=self.verbose > 0) as bar:
            for _ in range(self.depth):
                next_level = []
                for (node, idx), split in zip(level, self._split_level(D, level, b, base)):
                    if split is None:
                        continue  # a leaf
                    c, labels, iterations = split
                    n_iter = max(n_iter, iterations)
                    if len(c) < 2 or n_leaves + len(c) - 1 > n_words:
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
                if not level:  # nothing left to split: the deeper levels would be empty
                    break
        self.n_iter_ = n_iter
        self.node_centers_ = np.asarray(centres, np.float32)
        self.node_first_child_ = np.asarray(first_child, np.int64)
        self.node_n_children_ = np.asarray(n_children, np.int64)
        self.node_word_ = _number_leaves(self.node_first_child_, self.node_n_children_)
        self.n_words_ = int(self.node_word_.max()) + 1
        self.cluster_centers_ = self._leaf_centers()

    def _split_level(self, D, level, b, base):
        """The k-means of every node of a level with at least ``b`` points (None for the
        others), nodes in ``n_jobs`` threads (the kernels release the GIL); every node has
        its own random stream, so the tree does not depend on the threads."""
        def split(item):
            node, idx = item
            if len(idx) < b or b < 2:
                return None
            points = D if len(idx) == len(D) else D[idx]  # the root: no copy
            return kmeans(points, b, np.random.default_rng([base, node]), self.max_iter)

        threads = n_threads(self.n_jobs)
        if threads <= 1 or len(level) <= 1:
            return [split(item) for item in level]
        with ThreadPoolExecutor(threads) as pool:
            return list(pool.map(split, level))

    def _descend(self, D):
        words, bad = descend(D, self.node_centers_, self.node_first_child_,
                             self.node_n_children_, self.node_word_, n_threads(self.n_jobs))
        if bad:  # values too large for float32 squares get their own message
            self._check_magnitude(D[np.isfinite(D).all(axis=1)], "X")
            raise ValueError(f"X has NaN or inf descriptors ({bad} of {len(D)})")
        return words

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
        out = [words[a:b] for a, b in itertools.pairwise(bounds)]
        return out[0] if single else out

    def kneighbors(self, X, n_neighbors=5):
        """The ``n_neighbors`` nearest words of every descriptor, by exact search.

        Every leaf centre (``cluster_centers_``) is compared with every descriptor, as
        scikit-learn's ``NearestNeighbors(algorithm="brute").kneighbors`` does (screened
        in float32, the nearest few measured again in float64, so that the distances are
        exact and equal ones are ordered by word), not by the
        tree's greedy descent that :meth:`predict` follows: the nearest word here can
        differ from the word ``predict`` gives (the descent's first level may turn away
        from it). Equal distances: the lower word first. The descriptors are searched in
        blocks of at most about 64 MB of work arrays (fewer descriptors a block the more
        words and neighbours), so that memory beyond the result stays bounded. The matrix
        products run on as many BLAS threads as ``n_jobs`` gives cores (None: one), as the
        descent does.

        Parameters
        ----------
        X : ndarray of shape (n, d), SuperpixelFeatures or list of SuperpixelFeatures
        n_neighbors : int, default=5
            At most ``n_words_``.

        Returns
        -------
        distances : ndarray of float64, shape (n, n_neighbors)
            Euclidean, nearest first.
        words : ndarray of int32, shape (n, n_neighbors)
            For a list of SuperpixelFeatures, a list of ``(distances, words)``, one per image.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import HierarchicalVocabulary
        >>> X = np.random.default_rng(2).random((300, 3)).astype(np.float32)
        >>> voc = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(X)
        >>> dist, words = voc.kneighbors(voc.cluster_centers_[:2], n_neighbors=3)
        >>> words[:, 0].tolist(), dist[:, 0].tolist()
        ([0, 1], [0.0, 0.0])
        """
        check_is_fitted(self, "node_centers_")
        if isinstance(n_neighbors, bool) or not isinstance(n_neighbors, numbers.Integral) \
                or not 1 <= n_neighbors <= self.n_words_:
            raise ValueError(f"n_neighbors must be an integer in [1, n_words_={self.n_words_}]"
                             f", got {n_neighbors!r}")
        single = isinstance(X, SuperpixelFeatures)
        D, features = self._split(X, reset=False)
        with blas_threads(n_threads(self.n_jobs)):
            dist, words = _nearest_words(D, self._leaf_centers(), int(n_neighbors))
        if features is None or single:
            return dist, words
        bounds = np.cumsum([0] + [f.segmentation.n_segments for f in features])
        return [(dist[a:b], words[a:b]) for a, b in itertools.pairwise(bounds)]

    def word_maps(self, features, words):
        """The :class:`WordMap` of every image from its features and the concatenated words.

        Parameters
        ----------
        features : list of SuperpixelFeatures
        words : ndarray of int, shape (total superpixels,)
            E.g. the words of ``predict(features)``, concatenated.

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
        >>> voc.word_maps(f, voc.predict(f[0]))[0].words.tolist() == voc.predict(f[0]).tolist()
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


# what a block of the search holds at once, about: the float32 screen's, and the exact
# search's (whose differences to every candidate word are float64)
_SCREEN_BYTES = 64 * 2 ** 20
_NEAREST_BYTES = 16 * 2 ** 20


_SCREEN_EXTRA = 8  # candidates beyond k that the float32 screen keeps for the exact step


def _nearest_words(D, centres, k):
    """:func:`_nearest_words_exact`'s answer, bit for bit, screened in float32 first:
    squared distances ``|c|^2 - 2 x.c`` in float32 (one matrix product a block of rows,
    as scikit-learn's brute-force search computes them), the ``k + 8`` smallest kept, and
    their distances computed exactly in float64 from the differences. A word left out
    has a screened distance at least the largest kept one, so it cannot be among the
    ``k`` nearest unless that screen is within its rounding bound of the exact ``k``-th
    distance; the rows where it is (near-ties, rare) are searched again by
    :func:`_nearest_words_exact`."""
    C = np.asarray(centres)
    if C.dtype != np.float32:  # float32 centres (a vocabulary's) are used as they are: their
        C = C.astype(np.float64)  # differences to float64 rows are float64, the same bits
    m, d = C.shape
    c = min(m, k + _SCREEN_EXTRA)
    if c == m:  # every word a candidate: nothing to screen
        return _nearest_words_exact(D, C, k)
    C32 = C.astype(np.float32, copy=False)
    cc = np.einsum("ij,ij->i", C, C, dtype=np.float64)
    cc32 = cc.astype(np.float32)
    # float32 rounding of |c|^2 - 2 x.c: below (d + 2) eps32 (|c|^2 + 2 |x| |c|), at most
    # (d + 2) eps32 (2 |c|^2 + |x|^2); four times that as the margin
    slack = 4.0 * (d + 2) * float(np.finfo(np.float32).eps)
    top = 2.0 * float(cc.max())
    dist = np.empty((len(D), k))
    words = np.empty((len(D), k), np.int32)
    rows = max(1, _SCREEN_BYTES // (4 * 2 * m + 8 * 3 * c * d + 8 * 2 * d))
    for a in range(0, len(D), rows):
        x32 = np.asarray(D[a:a + rows], np.float32)
        x = x32.astype(np.float64)
        screen = cc32[None, :] - 2.0 * (x32 @ C32.T)
        idx = np.argpartition(screen, c - 1, axis=1)[:, :c]
        edge = np.take_along_axis(screen, idx, axis=1).max(axis=1).astype(np.float64)
        del screen
        exact2 = _squared_distances(x, C, idx)  # (rows, c), float64
        order = np.lexsort((idx, exact2), axis=1)[:, :k]
        kth2 = np.take_along_axis(exact2, order[:, -1:], axis=1)[:, 0]
        xx = np.einsum("ij,ij->i", x, x)
        dist[a:a + len(x)] = np.sqrt(np.take_along_axis(exact2, order, axis=1))
        words[a:a + len(x)] = np.take_along_axis(idx, order, axis=1)
        # a word outside the candidates is at |x|^2 + its screen >= |x|^2 + edge, less the
        # two roundings: not nearer than the k-th where that stays above it
        unsure = np.flatnonzero(edge + xx - 2.0 * slack * (xx + top) <= kth2)
        if len(unsure):
            dist[a + unsure], words[a + unsure] = _nearest_words_exact(x[unsure], C, k)
    return dist, words


def _squared_distances(x, C, idx):
    """``|x_i - C[idx[i, j]]|^2`` from the differences, in float64: one column of ``idx``
    at a time (a (rows, d) difference, where the whole (rows, columns, d) block is many
    times the cache), each row summed as ``((C[idx] - x[:, None]) ** 2).sum(axis=2)``
    sums it, so the same bits."""
    out = np.empty(idx.shape)
    for j in range(idx.shape[1]):
        diff = C[idx[:, j]] - x
        np.multiply(diff, diff, out=diff)
        out[:, j] = diff.sum(axis=1)
    return out


def _nearest_words_exact(D, centres, k):
    """(distances, words) of the ``k`` nearest ``centres`` of every row of ``D``, nearest
    first: squared distances ``|c|^2 - 2 x.c`` (``|x|^2`` is the same along a row) in
    float64, one matrix product a block of rows; the ``k`` smallest taken (with every word
    within rounding of the ``k``-th, where there are such) and their distances computed
    again from the differences, so that they are exact, and sorted (equal distances: the
    lower word first). A block holds as many rows as keep its arrays (the squared
    distances to every centre, the differences to the ``k`` taken) near
    ``_NEAREST_BYTES``, one row at the least."""
    C = np.asarray(centres, np.float64)
    m, d = C.shape
    cc = np.einsum("ij,ij->i", C, C)
    # the rounding of |c|^2 - 2 x.c against the exact |x - c|^2 - |x|^2 is below
    # d eps (|c|^2 + 2 |x| |c|) <= d eps (2 |c|^2 + |x|^2): twice that apart, two words
    # may be as near
    slack = 4.0 * (d + 2) * np.finfo(np.float64).eps
    dist = np.empty((len(D), k))
    words = np.empty((len(D), k), np.int32)
    rows = max(1, _NEAREST_BYTES // (8 * (3 * m + 3 * k * d + 2 * d)))
    for a in range(0, len(D), rows):
        x = np.asarray(D[a:a + rows], np.float64)
        d2 = cc[None, :] - 2.0 * (x @ C.T)
        if k < m:
            idx = np.argpartition(d2, k - 1, axis=1)[:, :k]
            kth = np.take_along_axis(d2, idx, axis=1).max(axis=1)
            tol = slack * (np.einsum("ij,ij->i", x, x) + 2.0 * cc.max())
            near = d2 <= (kth + tol)[:, None]
            del d2
            crowded = np.flatnonzero(near.sum(axis=1) > k)
        else:
            idx, crowded = np.broadcast_to(np.arange(m), (len(x), m)), ()
        exact = np.sqrt(_squared_distances(x, C, idx))
        order = np.lexsort((idx, exact), axis=1)
        dist[a:a + len(x)] = np.take_along_axis(exact, order, axis=1)
        words[a:a + len(x)] = np.take_along_axis(idx, order, axis=1)
        for i in crowded:  # words tied (within rounding) at the k-th: the exact lowest
            cand = np.flatnonzero(near[i])
            e = np.sqrt(((C[cand] - x[i]) ** 2).sum(axis=1))
            pick = np.lexsort((cand, e))[:k]
            dist[a + i], words[a + i] = e[pick], cand[pick]
    return dist, words


def _finite(a):
    """Whether a float32 array holds no NaN or inf (a float64 sum: one pass, no mask)."""
    return bool(np.isfinite(np.add.reduce(a.ravel(), dtype=np.float64)))


def _number_leaves(first_child, n_children):
    """The word of every node: the leaves numbered depth-first, -1 inside."""
    word = np.full(len(n_children), -1, np.int32)
    stack, n_words = [0], 0
    while stack:
        node = stack.pop()
        if n_children[node] == 0:
            word[node] = n_words
            n_words += 1
        else:
            f, n = first_child[node], n_children[node]
            stack.extend(range(f + n - 1, f - 1, -1))
    return word


class _TrainingSample:
    """The descriptors a vocabulary tree is built from, collected image by image.

    Every descriptor gets a key, uniform in [0, 1) from its own image's stream
    (``default_rng([base, 1, image])``), and the ``cap`` descriptors of smallest key are kept:
    a uniform sample without replacement that does not depend on how the images were
    chunked or on how many workers described them. Up to ``cap`` descriptors in all, every
    one is kept, in input order (the tree is then the one of the whole data). Memory: at
    most ``cap`` descriptors, plus a pending block of at most ``_PENDING`` rows.
    """

    _PENDING = 1 << 18

    def __init__(self, cap, base):
        self.cap, self.base = cap, base
        self.n_images = self.n_total = 0
        self._blocks = []  # below the cap: every image's descriptors, in order
        self._pending = []  # above it: (keys, positions, descriptors) not merged yet
        self._n_pending = 0
        self._held = None  # above it: (keys, positions, descriptors) of the sample

    def add(self, D):
        """Offer the descriptors of the next image (float32, shape (n, d))."""
        image, start = self.n_images, self.n_total
        self.n_images += 1
        self.n_total += len(D)
        if self._held is None:
            self._blocks.append(D)
            if self.cap is not None and self.n_total > self.cap:
                self._held = self._select_blocks()  # from here on, keys
            return
        self._offer(image, start, D)
        if self._n_pending >= self._PENDING:
            self._merge()

    def _offer(self, image, start, D):
        keys = np.random.default_rng([self.base, 1, image]).random(len(D))
        self._pending.append((keys, np.arange(start, start + len(D)), D))
        self._n_pending += len(D)

    def _take_pending(self):
        if len(self._pending) == 1:  # one block (a plain array): not copied
            keys, pos, D = self._pending[0]
        else:
            keys, pos, D = (np.concatenate(parts) for parts in zip(*self._pending))
        self._pending, self._n_pending = [], 0
        return keys, pos, D

    def _select_blocks(self):
        """The sample when the cap is first crossed: the ``cap`` smallest keys of the blocks
        held so far, their rows copied block by block into the sample (each block let go
        once copied, so that the two are not held whole at once)."""
        blocks, self._blocks = self._blocks, []
        keys = np.concatenate([np.random.default_rng([self.base, 1, i]).random(len(b))
                               for i, b in enumerate(blocks)])
        keep = _smallest(keys, np.arange(len(keys)), self.cap)  # sorted positions
        D = np.empty((len(keep), blocks[0].shape[1]), np.float32)
        lo, filled = 0, 0
        for i in range(len(blocks)):
            block, blocks[i] = blocks[i], None
            rows = keep[np.searchsorted(keep, lo):np.searchsorted(keep, lo + len(block))] - lo
            D[filled:filled + len(rows)] = block[rows]
            filled += len(rows)
            lo += len(block)
            del block
        return keys[keep], keep.astype(np.int64), D

    def _merge(self):
        if not self._pending:
            return
        keys, pos, D = self._take_pending()
        hk, hp, hd = self._held
        both = _smallest(np.concatenate([hk, keys]), np.concatenate([hp, pos]), self.cap)
        staying = np.zeros(len(hk), bool)
        staying[both[both < len(hk)]] = True
        incoming = both[both >= len(hk)] - len(hk)
        slots = np.flatnonzero(~staying)  # as many as come in: the sample stays full
        hk[slots], hp[slots], hd[slots] = keys[incoming], pos[incoming], D[incoming]

    def descriptors(self):
        """(the sample in input order, the number of descriptors offered). The sample is
        handed over: what it held is released, so that only the ordered copy remains."""
        if self._held is None:
            blocks, self._blocks = self._blocks, []
            return (blocks[0] if len(blocks) == 1 else np.concatenate(blocks)), self.n_total
        self._merge()
        (_, pos, D), self._held = self._held, None
        permute_rows(D, np.argsort(pos))  # its own copy: reordered in place
        return D, self.n_total


def _smallest(keys, positions, k):
    """Indices of the ``k`` smallest keys, ties at the threshold broken by position."""
    if k >= len(keys):
        return np.arange(len(keys))
    kth = np.partition(keys, k - 1)[k - 1]
    below = np.flatnonzero(keys < kth)
    tied = np.flatnonzero(keys == kth)
    tied = tied[np.argsort(positions[tied], kind="stable")][:k - len(below)]
    return np.sort(np.concatenate([below, tied]))


class _PatchSums:
    """The running sums behind the word patches: per word, the masked patch colours and
    the mask weights of its superpixels, added image by image in training order (so that
    a fit streamed in chunks adds exactly what an in-memory fit adds)."""

    def __init__(self, n_words, size):
        self.size = size
        self.total = np.zeros((n_words, size * size * 3))
        self.weight = np.zeros((n_words, size * size))

    def add(self, rows, total, weight):
        """Add one image's sums (from :func:`image_patch_sums`)."""
        self.total[rows] += total
        self.weight[rows] += weight

    def pooled(self):
        """The sums of every word added up: a :class:`_PatchSums` of one word, all the
        superpixels (``patches()`` of it: their mean patch)."""
        out = _PatchSums(1, self.size)
        out.total[0] = self.total.sum(axis=0)
        out.weight[0] = self.weight.sum(axis=0)
        return out

    def patches(self):
        p, total, weight = self.size, self.total, self.weight
        w = np.repeat(weight, 3, axis=1)
        patches = np.where(w > 0, total / np.maximum(w, 1e-12), 0.0)
        # a patch pixel no superpixel of the word covered takes the word's mean colour
        mean = total.reshape(-1, p * p, 3).sum(1) / np.maximum(weight.sum(1), 1e-12)[:, None]
        patches = patches.reshape(-1, p * p, 3)
        empty = weight == 0
        patches[empty] = np.broadcast_to(mean[:, None, :], patches.shape)[empty]
        return patches.reshape(-1, p, p, 3).astype(np.float32)


def image_patch_sums(segmentation, words, size):
    """Package-internal: one image's contribution to the word patches, as
    ``(words present, their masked colour sums, their mask weight sums)`` (float64, one row
    a word present), small enough to come back from a worker."""
    return word_sums(patch_terms(segmentation, size), words)


def patch_terms(segmentation, size, image=None):
    """Package-internal: every superpixel's masked patch colours and mask weights, as
    ``(weighted (n, P * P * 3), masks (n, P * P))``, of ``image`` (default: the one that
    was segmented) under ``segmentation``: with the pixel-aligned image of the other
    condition, what the aligned patches sum."""
    n = segmentation.n_segments
    image = segmentation.image if image is None else image
    patches, masks = _extract_patches(np.ascontiguousarray(to_float_rgb(image), np.float32),
                                      segmentation, size)
    masks = masks.reshape(n, size * size)
    weighted = (patches.reshape(n, size * size, 3) * masks[:, :, None]).reshape(n, -1)
    return weighted, masks


def word_sums(terms, words):
    """Package-internal: the terms of :func:`patch_terms` summed by word, as
    :func:`image_patch_sums` returns them."""
    weighted, masks = terms
    n = len(masks)
    rows, inverse = np.unique(words, return_inverse=True)
    onehot = sparse.csr_matrix((np.ones(n), (inverse.ravel(), np.arange(n))),
                               shape=(len(rows), n))
    return rows, onehot @ weighted, onehot @ masks


def _run_params(estimator):
    """Package-internal: the ``n_jobs`` and ``verbose`` an estimator takes as parameters
    (a stage of your own may take neither: the attributes a parent's ``__init__`` sets are
    not parameters; a class set as a stage is no estimator and has none)."""
    get = getattr(estimator, "get_params", None)
    return {} if get is None or isinstance(estimator, type) else {
        k: v for k, v in get(deep=False).items() if k in ("n_jobs", "verbose")}


def quantiser(vocabulary, stage=None):
    """Package-internal: a copy of a fitted vocabulary that quantises (``predict``,
    ``transform``) but holds neither the word patches nor the word counts, so that
    sending it to every joblib worker of a prediction costs the tree alone. With
    ``stage`` (the vocabulary stage it was cloned from), the copy quantises with the
    stage's own ``n_jobs`` where both take it as a parameter (None: one thread in each
    worker), whatever the fitted vocabulary carries (``fit`` lends its own while it builds;
    a model file written before the fitted parts got their stages' back carries the
    fit's)."""
    check_is_fitted(vocabulary, "node_centers_")
    tree = copy.copy(vocabulary)
    for name in ("word_patches_", "word_counts_"):
        tree.__dict__.pop(name, None)
    jobs = _run_params(stage)
    if "n_jobs" in jobs and _run_params(tree).get("n_jobs", jobs["n_jobs"]) != jobs["n_jobs"]:
        tree.set_params(n_jobs=jobs["n_jobs"])
    return tree
