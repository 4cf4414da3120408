"""The translation dictionary: which word of one condition covers the same pixels as which
word of the other (reference section 7.2 and decision 7)."""

import numpy as np
from scipy import sparse
from sklearn.base import BaseEstimator, _fit_context
from sklearn.utils._param_validation import StrOptions
from sklearn.utils.validation import check_is_fitted

from ._model_format import Array, Scalar, Sparse, Transient
from ._parallel import parallel_map
from ._validation import N_JOBS_CONSTRAINT, RealInterval, is_list_like
from .types import WordMap

__all__ = ["TranslationDictionary", "apply_mass"]


def apply_mass(probabilities, mass):
    """Restrict every row of a row-stochastic sparse matrix by the mass rule, renormalised.

    Each row is sorted by probability, descending (ties: lower column first); the smallest
    prefix whose cumulative probability reaches ``mass`` is kept and renormalised to sum
    to 1. ``mass=1`` keeps every entry, ``"wta"`` only the most probable.

    Parameters
    ----------
    probabilities : scipy.sparse matrix, rows summing to 1 (or empty)
    mass : float in (0, 1] or "wta"

    Returns
    -------
    scipy.sparse.csr_matrix

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import sparse
    >>> from spacp.dictionary import apply_mass
    >>> P = sparse.csr_matrix(np.array([[0.5, 0.3, 0.2]]))
    >>> apply_mass(P, 0.6).toarray().round(3).tolist()
    [[0.625, 0.375, 0.0]]
    >>> apply_mass(P, "wta").toarray().tolist()
    [[1.0, 0.0, 0.0]]
    """
    P = sparse.csr_matrix(probabilities, dtype=np.float64)
    P.sum_duplicates()
    rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
    order = np.lexsort((P.indices, -P.data, rows))  # by row, probability desc, column
    data, cols, rows = P.data[order], P.indices[order], rows[order]
    first = np.r_[True, rows[1:] != rows[:-1]] if len(rows) else np.zeros(0, bool)
    if mass == "wta":
        keep = first
    else:
        csum = np.cumsum(data)
        row_start = np.maximum.accumulate(np.where(first, np.arange(len(data)), 0))
        before = csum - data - (csum[row_start] - data[row_start])  # mass before this entry
        # the first (most probable) entry always: the smallest prefix reaching any mass > 0
        keep = (before < float(mass) - 1e-12) | first
    data, cols, rows = data[keep], cols[keep], rows[keep]
    out = sparse.csr_matrix((data, (rows, cols)), shape=P.shape)
    totals = np.asarray(out.sum(axis=1)).ravel()
    scale = np.where(totals > 0, 1.0 / np.where(totals > 0, totals, 1.0), 0.0)
    return sparse.csr_matrix(sparse.diags(scale) @ out)


def _word_indices(words, n_words, what):
    """``words`` as int64 word indices of a vocabulary of ``n_words``: integers (or whole
    floats: 0.7 is no word, never truncated), 1-D, in ``[0, n_words)``; ``what`` names
    them in the errors."""
    words = np.asarray(words)
    if words.size and words.dtype.kind not in "iu":
        whole = words.dtype.kind == "f" and bool(np.all(words == np.round(words)))
        if not whole:  # 0.7 is no word: never truncate
            raise ValueError(f"{what} must be integer word indices, got dtype {words.dtype}"
                             f" (e.g. {words.ravel()[0]!r})")
    if words.ndim != 1:
        raise ValueError(f"{what} must be 1-D, got shape {words.shape}")
    if words.size and not (words.min() >= 0 and words.max() < n_words):
        raise ValueError(f"{what} must lie in [0, {n_words}), got [{words.min()}, "
                         f"{words.max()}]")
    return words.astype(np.int64)


def _check_word_map(m, what):
    """A WordMap's words as int64 indices, checked against its vocabulary's size and its
    segmentation's superpixels (one word each)."""
    n = m.n_words
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{what}.n_words must be a positive int (the vocabulary's size), "
                         f"got {n!r}")
    words = _word_indices(m.words, int(n), f"{what}.words")
    if len(words) != m.segmentation.n_segments:
        raise ValueError(f"{what} has {len(words)} words for {m.segmentation.n_segments} "
                         "superpixels: one word a superpixel")
    return words


def _count_pairs(pairs, n_a, n_b):
    """The co-occurrence counts of a chunk of pairs (source labels, source words, target
    labels, target words, target segment count), as a sparse matrix."""
    rows, cols, vals = [], [], []
    for la, wa, lb, wb, nb_seg in pairs:
        pair = la.ravel().astype(np.int64) * nb_seg + lb.ravel()
        uniq, count = np.unique(pair, return_counts=True)
        rows.append(wa[uniq // nb_seg])
        cols.append(wb[uniq % nb_seg])
        vals.append(count)
    m = sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n_a, n_b)).tocsr()
    m.sum_duplicates()
    return m


def count_pairs(pairs, n_a, n_b):
    """Package-internal: the co-occurrence counts of pairs of (source WordMap, target
    WordMap), as a sparse matrix of integers (source words, target words)."""
    return _count_pairs([(a.segmentation.labels, np.asarray(a.words), b.segmentation.labels,
                          np.asarray(b.words), b.segmentation.n_segments) for a, b in pairs],
                        n_a, n_b)


def sum_counts(parts):
    """Package-internal: the sum of sparse count matrices (integers: the same in any order)."""
    parts = [sparse.coo_matrix(part) for part in parts]
    counts = sparse.coo_matrix(
        (np.concatenate([p.data for p in parts]),
         (np.concatenate([p.row for p in parts]), np.concatenate([p.col for p in parts]))),
        shape=parts[0].shape).tocsr()
    counts.sum_duplicates()
    return counts


class TranslationDictionary(BaseEstimator):
    """Pixel co-occurrences of the words of two conditions, and the mass rule to translate.

    ``fit`` counts, over pixel-aligned image pairs, how many pixels carry source word ``a``
    in one image and target word ``b`` in the other: ``counts_[a, b]``, a sparse matrix,
    counted through the overlaps of the two segmentations (never a dense
    ``n_words x n_words`` array). ``translate`` gives ``P(b | a)`` restricted by the mass
    rule. A source word never seen in training translates as its nearest seen source
    word (by the vocabulary's centres, when given to ``fit``), else as the overall target
    distribution.

    Parameters
    ----------
    mass : float in (0, 1] or "wta", default=1.0
        Probability mass of the translations kept: the smallest set of most probable target
        words holding this much; 1.0 keeps all (the paper's default), "wta" only the most
        probable (winner takes all).
    n_jobs : int or None, default=None
        Image pairs counted in parallel through joblib (in chunks of 32 pairs).

    Attributes
    ----------
    counts_ : scipy.sparse.csr_matrix of shape (n_source_words, n_target_words)
    n_source_words_, n_target_words_ : int
    source_fallback_ : ndarray of int, shape (n_source_words,)
        The seen source word every source word translates as (itself if seen, -1 for the
        overall target distribution).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.types import Segmentation, WordMap
    >>> from spacp import TranslationDictionary
    >>> seg = Segmentation.from_labels(np.zeros((2, 3)), np.array([[0, 0, 1], [0, 0, 1]]))
    >>> src = WordMap(seg, np.array([0, 1]), 2)
    >>> dst = WordMap(Segmentation.from_labels(np.zeros((2, 3)), np.array([[0, 1, 1], [0, 1, 1]])),
    ...               np.array([2, 0]), 3)
    >>> d = TranslationDictionary().fit([src], [dst])
    >>> d.counts_.toarray().tolist()
    [[2, 0, 2], [2, 0, 0]]
    >>> d.translate([0]).toarray().tolist()
    [[0.5, 0.0, 0.5]]
    """

    _parameter_constraints = {
        "mass": [RealInterval(0, 1, closed="right"), StrOptions({"wta"})],  # True is no mass
        "n_jobs": N_JOBS_CONSTRAINT,
    }

    # the fitted state in a model file (docs/model-format.md)
    _spacp_state = {
        "n_source_words_": Scalar("int", 0),
        "n_target_words_": Scalar("int", 0),
        "counts_": Sparse("int64", ("n_source_words_", "n_target_words_")),
        "source_fallback_": Array("int64", ("n_source_words_",), -1, "n_source_words_"),
        "target_fallback_": Array("int64", ("n_target_words_",), -1, "n_target_words_"),
        "_cache": Transient(dict),
    }

    def _spacp_check_state(self):
        """For a loaded model file: counts are positive (a fit stores only the pairs it
        counted: a row of stored zeros would be a seen word translated into nothing, black),
        and every fallback is -1 or a word that has counts."""
        if self.counts_.nnz and self.counts_.data.min() <= 0:
            raise ValueError("counts_ holds counts of 0 or below; a fitted dictionary stores "
                             "only the pairs it counted")
        seen_source = np.diff(self.counts_.indptr) > 0
        seen_target = np.bincount(self.counts_.indices, minlength=self.n_target_words_) > 0
        for name, seen in (("source", seen_source), ("target", seen_target)):
            fb = getattr(self, f"{name}_fallback_")
            ok = (fb == -1) | seen[np.maximum(fb, 0)]
            if not ok.all():
                raise ValueError(f"{name}_fallback_ points at words without counts")

    def __init__(self, mass=1.0, n_jobs=None):
        self.mass = mass
        self.n_jobs = n_jobs

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, source_word_maps, target_word_maps, source_centers=None, target_centers=None):
        """Count the pixel co-occurrences of source and target words over aligned pairs.

        Parameters
        ----------
        source_word_maps, target_word_maps : list of WordMap
            Pair ``i`` shows the same place, pixel for pixel.
        source_centers, target_centers : ndarray of shape (n_words, d), optional
            The vocabularies' word centres, to translate unseen words as their nearest seen
            word (in either direction).

        Returns
        -------
        self

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.types import Segmentation, WordMap
        >>> from spacp import TranslationDictionary
        >>> seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
        >>> TranslationDictionary().fit([WordMap(seg, np.array([1, 0]), 2)],
        ...                             [WordMap(seg, np.array([0, 1]), 2)]).counts_.nnz
        2
        """
        for name, maps in (("source", source_word_maps), ("target", target_word_maps)):
            if isinstance(maps, WordMap) or not is_list_like(maps):
                raise ValueError(f"{name}_word_maps is a {type(maps).__name__}; expected a "
                                 "list of WordMap (one a pair, [word_map] for one)")
        src, dst = list(source_word_maps), list(target_word_maps)
        if not src:
            raise ValueError("no word maps to count: source_word_maps is empty")
        if len(src) != len(dst):
            raise ValueError(f"{len(src)} source word maps but {len(dst)} target word maps")
        for name, maps in (("source", src), ("target", dst)):
            for i, m in enumerate(maps):
                if not isinstance(m, WordMap):
                    raise ValueError(f"{name}_word_maps[{i}] is a {type(m).__name__}, not a WordMap")
        n_a, n_b = src[0].n_words, dst[0].n_words
        pairs = []
        for i, (a, b) in enumerate(zip(src, dst)):
            words = {}
            for name, m, n in (("source", a, n_a), ("target", b, n_b)):
                words[name] = _check_word_map(m, f"{name}_word_maps[{i}]")
                if m.n_words != n:
                    raise ValueError(f"{name}_word_maps[{i}] comes from a vocabulary of "
                                     f"{m.n_words} words, the others from {n}")
            la, lb = a.segmentation.labels, b.segmentation.labels
            if la.shape != lb.shape:
                raise ValueError(f"pair {i}: the source image is {la.shape[1]}x{la.shape[0]}, "
                                 f"the target {lb.shape[1]}x{lb.shape[0]}; pairs must be aligned")
            pairs.append((la, words["source"], lb, words["target"],
                          b.segmentation.n_segments))
        n_a, n_b = int(n_a), int(n_b)
        chunks = [(pairs[c:c + 32], n_a, n_b) for c in range(0, len(pairs), 32)]
        return self._from_counts(sum_counts(parallel_map(_count_pairs, chunks, self.n_jobs)),
                                 source_centers, target_centers)

    @_fit_context(prefer_skip_nested_validation=True)
    def _from_counts(self, counts, source_centers=None, target_centers=None):
        """Package-internal: fit from counted co-occurrences (a sparse matrix of integers
        of shape (source words, target words)), as a fit streamed pair by pair counts them."""
        counts = sparse.csr_matrix(counts, dtype=np.int64)
        source_centers = _check_centers(source_centers, counts.shape[0], "source")
        target_centers = _check_centers(target_centers, counts.shape[1], "target")
        self.counts_ = counts
        self.n_source_words_, self.n_target_words_ = self.counts_.shape
        self.source_fallback_ = _fallback(self.counts_, source_centers)
        self.target_fallback_ = _fallback(self.counts_.T.tocsr(), target_centers)
        self._cache = {}
        return self

    def effective_mass(self, mass=None):
        """The mass rule that ``translation_matrix(mass)`` applies: ``mass`` checked, None
        read as the ``mass`` parameter, numbers as floats (so that 1 and 1.0 are one rule).

        Parameters
        ----------
        mass : float in (0, 1], "wta" or None

        Returns
        -------
        float or "wta"

        Examples
        --------
        >>> from spacp import TranslationDictionary
        >>> TranslationDictionary(mass=1).effective_mass(), TranslationDictionary().effective_mass("wta")
        (1.0, 'wta')
        """
        mass = self.mass if mass is None else mass
        if mass != "wta":
            if isinstance(mass, (str, bool, np.bool_)) or not (0 < float(mass) <= 1):
                raise ValueError(f"mass must be a float in (0, 1] or 'wta', got {mass!r}")
            mass = float(mass)
        return mass

    def translation_matrix(self, mass=None):
        """``P(target | source)`` of every source word after the mass rule (cached per mass).

        Unseen source words take the row of their fallback (see ``source_fallback_``).

        Parameters
        ----------
        mass : float in (0, 1], "wta" or None
            None uses the ``mass`` parameter.

        Returns
        -------
        scipy.sparse.csr_matrix of shape (n_source_words, n_target_words)

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.types import Segmentation, WordMap
        >>> from spacp import TranslationDictionary
        >>> seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
        >>> d = TranslationDictionary().fit([WordMap(seg, np.array([0, 0]), 1)],
        ...                                 [WordMap(seg, np.array([0, 1]), 2)])
        >>> d.translation_matrix("wta").toarray().tolist()
        [[1.0, 0.0]]
        """
        check_is_fitted(self, "counts_")
        mass = self.effective_mass(mass)
        if mass not in self._cache:
            counts = self.counts_.astype(np.float64)
            totals = np.asarray(counts.sum(axis=1)).ravel()
            prior = np.asarray(counts.sum(axis=0)).ravel()
            prior = prior / max(prior.sum(), 1)
            P = sparse.diags(1.0 / np.where(totals > 0, totals, 1.0)) @ counts
            fb = self.source_fallback_
            rows = np.where(fb >= 0, fb, 0)
            P = sparse.csr_matrix(P)[rows]
            unseen_all = fb < 0
            if unseen_all.any():  # no centres to find a neighbour: the overall distribution
                P = sparse.lil_matrix(P)
                for r in np.flatnonzero(unseen_all):
                    P[r] = prior
                P = sparse.csr_matrix(P)
            self._cache[mass] = apply_mass(P, mass)
        return self._cache[mass]

    def translate(self, words, mass=None):
        """The translation distribution of every given source word.

        Parameters
        ----------
        words : array_like of int
        mass : float in (0, 1], "wta" or None
            None uses the ``mass`` parameter.

        Returns
        -------
        scipy.sparse.csr_matrix of shape (len(words), n_target_words)
            Row ``i`` is ``P(target | words[i])`` after the mass rule, summing to 1.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.types import Segmentation, WordMap
        >>> from spacp import TranslationDictionary
        >>> seg = Segmentation.from_labels(np.zeros((1, 4)), np.array([[0, 1, 2, 3]]))
        >>> d = TranslationDictionary(mass=0.5).fit([WordMap(seg, np.array([0, 0, 0, 1]), 2)],
        ...                                         [WordMap(seg, np.array([0, 0, 1, 1]), 2)])
        >>> d.translate([0, 1]).toarray().tolist()
        [[1.0, 0.0], [0.0, 1.0]]
        """
        T = self.translation_matrix(mass)
        return T[_word_indices(words, self.n_source_words_, "words")]

    def inverse(self):
        """The dictionary of the other direction (transposed counts), without refitting.

        Returns
        -------
        TranslationDictionary

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.types import Segmentation, WordMap
        >>> from spacp import TranslationDictionary
        >>> seg = Segmentation.from_labels(np.zeros((1, 2)), np.array([[0, 1]]))
        >>> d = TranslationDictionary().fit([WordMap(seg, np.array([0, 1]), 2)],
        ...                                 [WordMap(seg, np.array([2, 2]), 3)])
        >>> d.inverse().counts_.shape
        (3, 2)
        """
        check_is_fitted(self, "counts_")
        inv = TranslationDictionary(mass=self.mass, n_jobs=self.n_jobs)
        inv.counts_ = self.counts_.T.tocsr()
        inv.n_source_words_, inv.n_target_words_ = self.n_target_words_, self.n_source_words_
        inv.source_fallback_, inv.target_fallback_ = self.target_fallback_, self.source_fallback_
        inv._cache = {}
        return inv

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cache"] = {}  # recomputed on demand; keeps saved models small
        return state


def _check_centers(centers, n_words, name):
    """``{name}_centers`` as float64 ``(n_words, d)``, finite, or None."""
    if centers is None:
        return None
    try:
        out = np.asarray(centers, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}_centers is not an array of numbers ({exc})") from None
    if out.ndim != 2 or out.shape[0] != n_words or out.shape[1] < 1:
        raise ValueError(f"{name}_centers has shape {out.shape}; expected one centre a "
                         f"{name} word, ({n_words}, d)")
    if not np.isfinite(out).all():
        raise ValueError(f"{name}_centers holds NaN or inf")
    return out


def _fallback(counts, centers):
    """For every row of counts: itself if it has counts, else the nearest row that has
    (by the centres), or -1 without centres."""
    seen = np.asarray(counts.sum(axis=1)).ravel() > 0
    out = np.where(seen, np.arange(counts.shape[0]), -1)
    unseen = np.flatnonzero(~seen)
    if unseen.size and seen.any() and centers is not None:
        seen_idx = np.flatnonzero(seen)
        S = centers[seen_idx]
        s_sq = (S * S).sum(1)
        for start in range(0, unseen.size, 1024):
            block = unseen[start:start + 1024]
            U = centers[block]
            d = s_sq[None, :] - 2 * U @ S.T
            out[block] = seen_idx[d.argmin(axis=1)]
    return out
