"""FAB-MAP 1.0 (Cummins and Newman 2008) as openFABMAP computes it (reference section 3).

- Bag of words: SIFT keypoints and descriptors (OpenCV's, free), quantised by a k-means
  vocabulary (:class:`~spacp.HierarchicalVocabulary`); an image becomes a binary observation
  ``z`` (word present or not).
- :class:`ChowLiuTree`: smoothed marginals ``P(z_q = 1) = 0.98 f_q + 0.01``, raw joint
  frequencies, mutual information of every pair of words (pairs below ``lower_info_bound``
  dropped), a maximum spanning tree (``scipy.sparse.csgraph.minimum_spanning_tree`` of -MI)
  rooted at the first word of the strongest edge; words left without an edge are
  independent (their own marginal). Conditionals ``0.98 count / total + 0.01`` (0.01 when the
  parent state never occurs).
- The detector model ``P(z=1 | e=1) = p_z_given_e``, ``P(z=1 | e=0) = p_z_given_not_e``; a
  place from one observation ``z_L`` has ``P(e_q=1 | L) = A P(z_q=1) / (A P(z_q=1) + B
  (1 - P(z_q=1)))`` with ``A = P(z = z_Lq | e=1)``, ``B = P(z = z_Lq | e=0)``; the term of word
  q is ``sum_e P(e | L) beta / (alpha + beta)`` with
  ``alpha = P(Z_q = z) P(Z_q = not z | e) P(Z_q = not z | Z_p = z_p)`` and
  ``beta = P(Z_q = not z) P(Z_q = z | e) P(Z_q = z | Z_p = z_p)``.
- The new place: mean-field (``P(e | L)`` replaced by the marginal) or sampled (the
  log-mean-exp of the likelihoods of ``n_samples`` training observations); the posterior over
  ``[new place, database places]`` with a uniform prior, smoothed
  ``0.99 p + 0.01 / (n + 1)``.
"""


import cv2
import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from .._io import check_image_pixels
from .._model_format import Array, Nested, Scalar
from .._pixels import to_uint8
from .._validation import RANDOM_STATE_CONSTRAINT, IntInterval, RealInterval, check_images
from ..vocabulary import HierarchicalVocabulary
from .base import PlaceMatcher

__all__ = ["ChowLiuTree", "FabMap", "fabmap_log_likelihood"]


class ChowLiuTree(BaseEstimator):
    """The Chow-Liu tree of binary word observations (openFABMAP's ``ChowLiuTree``).

    Parameters
    ----------
    lower_info_bound : float, default=0.0005
        Pairs with less mutual information are no edge.

    Attributes
    ----------
    marginal_ : ndarray (n_words,)  smoothed ``P(z_q = 1)``
    parent_ : ndarray of int (n_words,)  parent word, -1 for roots and independent words
    p_given_parent_ : ndarray (n_words, 2)  ``P(z_q = 1 | z_parent = 0 / 1)``
    mutual_information_ : ndarray (n_words, n_words)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition.fabmap import ChowLiuTree
    >>> rng = np.random.default_rng(0)
    >>> a = rng.random(500) < 0.5
    >>> Z = np.stack([a, a ^ (rng.random(500) < 0.05), rng.random(500) < 0.3], axis=1)
    >>> tree = ChowLiuTree().fit(Z)
    >>> tree.edges().tolist()
    [[0, 1]]
    """

    _parameter_constraints = {"lower_info_bound": [RealInterval(0, None, closed="left")]}

    # the fitted state in a model file (docs/model-format.md)
    _spacp_state = {
        "n_features_in_": Scalar("int", 1),
        "mutual_information_": Array("float64", ("n_features_in_", "n_features_in_")),
        "marginal_": Array("float64", ("n_features_in_",)),
        "parent_": Array("int64", ("n_features_in_",), -1, "n_features_in_"),
        "root_": Scalar("int", 0, "n_features_in_"),
        "p_given_parent_": Array("float64", ("n_features_in_", 2)),
    }

    def __init__(self, lower_info_bound=0.0005):
        self.lower_info_bound = lower_info_bound

    def _spacp_check_state(self):
        """For a loaded model file: the probabilities are probabilities (NaN or 7 gave
        every query the score NaN and no match, silently) and the information finite."""
        for name in ("marginal_", "p_given_parent_"):
            p = getattr(self, name)
            if not (np.isfinite(p).all() and (p >= 0).all() and (p <= 1).all()):
                raise ValueError(f"{name} holds values that are not probabilities in [0, 1]")
        if not np.isfinite(self.mutual_information_).all():
            raise ValueError("mutual_information_ holds values that are not finite")

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, Z, y=None):
        """Learn the tree from binary observations ``Z`` of shape (n_images, n_words).

        Parameters
        ----------
        Z : array_like of bool, shape (n_images, n_words)
        y : ignored

        Returns
        -------
        self
        """
        Z = _check_binary(validate_data(self, Z, dtype=None, ensure_min_samples=2))
        self.mutual_information_, self.marginal_ = _mutual_information(Z)
        self.parent_, self.root_ = _chow_liu_forest(self.mutual_information_,
                                                    self.lower_info_bound)
        self.p_given_parent_ = _conditionals(Z, self.parent_, self.marginal_)
        return self

    def edges(self):
        """The tree's edges ``(parent, child)``, shape (n_edges, 2)."""
        check_is_fitted(self, "parent_")
        child = np.flatnonzero(self.parent_ >= 0)
        return np.stack([self.parent_[child], child], axis=1)


def _check_binary(Z):
    """Binary observations (a checked 2-D array) as float64, or a ValueError."""
    if Z.dtype != bool:
        if Z.dtype.kind not in "iuf":
            raise ValueError(f"Z must hold binary observations, got dtype {Z.dtype}")
        bad = Z[(Z != 0) & (Z != 1)]
        if bad.size:
            raise ValueError(f"Z must hold binary observations (bool, or 0 and 1), got "
                             f"{bad[0].item()!r}")
    return Z.astype(np.float64)


def _mutual_information(Z):
    """The mutual information of every pair of words (smoothed marginals), and the
    marginals."""
    n, v = Z.shape
    n1 = Z.sum(axis=0)
    marginal = 0.98 * n1 / n + 0.01
    N11 = Z.T @ Z
    N10 = n1[:, None] - N11
    N01 = n1[None, :] - N11
    N00 = n - N11 - N10 - N01
    pa = np.stack([1 - marginal, marginal])  # P(z=0), P(z=1)
    mi = np.zeros((v, v))
    with np.errstate(divide="ignore", invalid="ignore"):
        for za, zb, N in ((1, 1, N11), (1, 0, N10), (0, 1, N01), (0, 0, N00)):
            P = N / n
            term = P * np.log(P / (pa[za][:, None] * pa[zb][None, :]))
            mi += np.where(P > 0, term, 0.0)
    np.fill_diagonal(mi, 0.0)
    return mi, marginal


def _chow_liu_forest(mi, lower_info_bound):
    """The maximum spanning forest of the pairs with at least ``lower_info_bound`` mutual
    information, every component oriented away from its root (the main root, the end of the
    strongest edge, first): (parent of every word or -1, the main root)."""
    v = len(mi)
    strong = np.triu(mi >= lower_info_bound, 1) & (mi > 0)
    graph = sparse.csr_matrix((-mi[strong], np.nonzero(strong)), shape=(v, v))
    mst = minimum_spanning_tree(graph)
    mst = (mst + mst.T).tocsr()
    parent = np.full(v, -1, dtype=np.int64)
    if not mst.nnz:
        return parent, 0
    coo = sparse.triu(mst).tocoo()
    strongest = np.argmin(coo.data)  # the most negative weight: the largest MI
    root = int(min(coo.row[strongest], coo.col[strongest]))
    seen = np.zeros(v, bool)
    order = [root] + [int(r) for r in np.unique(coo.row)] + [int(c) for c in np.unique(coo.col)]
    for r in order:
        if seen[r]:
            continue
        nodes, preds = breadth_first_order(mst, r, directed=False, return_predecessors=True)
        seen[nodes] = True
        for node in nodes:
            if preds[node] >= 0:
                parent[node] = preds[node]
    return parent, root


def _conditionals(Z, parent, marginal):
    """P(z_q = 1 | z_parent = s) for s = 0, 1, smoothed (a root: its marginal)."""
    cond = np.empty((Z.shape[1], 2))
    has = parent >= 0
    p = parent[has]
    q = np.flatnonzero(has)
    for s in (0, 1):
        zp = Z[:, p] if s == 1 else 1 - Z[:, p]
        total = zp.sum(axis=0)
        count = (zp * Z[:, q]).sum(axis=0)
        cond[has, s] = np.where(total > 0, 0.98 * count / np.maximum(total, 1) + 0.01, 0.01)
    cond[~has, 0] = cond[~has, 1] = marginal[~has]
    return cond


def _word_tables(tree, p_z_given_e, p_z_given_not_e):
    """log P(z_q | z_p, L) for every word as a table (V, z, z_parent, z_L), and the same
    with the mean-field place (V, z, z_parent)."""
    m = tree.marginal_
    has = tree.parent_ >= 0
    pz_e = np.array([p_z_given_not_e, p_z_given_e])  # P(z=1 | e)
    T = np.empty((len(m), 2, 2, 2))
    mf = np.empty((len(m), 2, 2))
    for zl in (0, 1):
        A = p_z_given_e if zl else 1 - p_z_given_e
        B = p_z_given_not_e if zl else 1 - p_z_given_not_e
        pe1 = A * m / (A * m + B * (1 - m))  # P(e_q = 1 | L)
        for z in (0, 1):
            for zp in (0, 1):
                p_cond = np.where(has, tree.p_given_parent_[:, zp], m)  # P(Z_q = 1 | Z_p = zp)
                p_z_parent = p_cond if z else 1 - p_cond
                p_notz_parent = 1 - p_z_parent
                p_z = m if z else 1 - m
                total = np.zeros(len(m))
                mean_field = np.zeros(len(m))
                for e, pe in ((1, pe1), (0, 1 - pe1)):
                    pz_given = pz_e[e] if z else 1 - pz_e[e]
                    alpha = p_z * (1 - pz_given) * p_notz_parent
                    beta = (1 - p_z) * pz_given * p_z_parent
                    with np.errstate(invalid="ignore", divide="ignore"):
                        frac = np.where(alpha + beta > 0, beta / (alpha + beta), 0.0)
                    total += pe * frac
                    mean_field += (m if e else 1 - m) * frac
                T[:, z, zp, zl] = np.log(np.maximum(total, 1e-300))
                mf[:, z, zp] = np.log(np.maximum(mean_field, 1e-300))
    return T, mf


def fabmap_log_likelihood(queries, places, tree, p_z_given_e=0.39, p_z_given_not_e=0.0):
    """``log p(Z_query | L)`` of every query against every place, and the mean-field new place.

    Parameters
    ----------
    queries : array_like of bool, shape (n_query, n_words)
    places : array_like of bool, shape (n_places, n_words)
    tree : ChowLiuTree
    p_z_given_e, p_z_given_not_e : float
        The detector model.

    Returns
    -------
    log_lik : ndarray, shape (n_query, n_places)
    log_lik_new : ndarray, shape (n_query,)
        Against the mean-field new place.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition.fabmap import ChowLiuTree, fabmap_log_likelihood
    >>> Z = np.random.default_rng(0).random((50, 6)) < 0.4
    >>> ll, new = fabmap_log_likelihood(Z[:3], Z, ChowLiuTree().fit(Z))
    >>> ll.shape, bool((ll.argmax(axis=1) == [0, 1, 2]).all())
    ((3, 50), True)
    """
    Q = np.asarray(queries).astype(np.int64)
    L = np.asarray(places).astype(np.float64)
    T, mf = _word_tables(tree, p_z_given_e, p_z_given_not_e)
    parent = np.where(tree.parent_ >= 0, tree.parent_, 0)
    zp = np.where(tree.parent_ >= 0, Q[:, parent], 0)  # (n_q, V); unused for roots
    words = np.arange(Q.shape[1])
    t0 = T[words[None, :], Q, zp, 0]  # (n_q, V): the term if the place did not see the word
    t1 = T[words[None, :], Q, zp, 1]
    log_lik = t0.sum(axis=1)[:, None] + (t1 - t0) @ L.T
    log_new = mf[words[None, :], Q, zp].sum(axis=1)
    return log_lik, log_new


class FabMap(PlaceMatcher):
    """FAB-MAP 1.0 with its own bag-of-words front end; similarity = place posterior.

    Parameters
    ----------
    n_words : int, default=1024
        Size of the SIFT vocabulary (a two-level vocabulary tree).
    image_width : int, default=320
        Images are resized to this width before SIFT (0: as they are).
    max_keypoints : int, default=300
        Strongest SIFT keypoints kept per image (at most 2**31 - 1, OpenCV's int).
    p_z_given_e, p_z_given_not_e : float, default=0.39, 0.0
        The detector model (openFABMAP's sample settings); ``p_z_given_not_e`` must be
        below ``p_z_given_e``.
    new_place : {"mean_field", "sampled"}, default="mean_field"
    n_samples : int, default=3000
        Training observations drawn (with replacement) for the sampled new place.
    lower_info_bound : float, default=0.0005
    random_state : int, RandomState or None

    Notes
    -----
    ``fit(database, training_images=None)`` learns the vocabulary and the Chow-Liu tree from
    ``training_images`` (the database itself if not given), then stores the database's
    observations. ``decision_function`` gives every query's posterior over the database
    places (the new place's share is left out); ``predict`` the most probable place.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.place_recognition import FabMap
    >>> route = make_route(n_frames=12, image_size=(120, 214), conditions=("summer",), random_state=0)
    >>> fm = FabMap(n_words=64, random_state=0).fit(route["summer"])
    >>> fm.predict(route["summer"][3:5]).index.tolist()
    [3, 4]
    """

    # the fitted state in a model file (docs/model-format.md)
    _spacp_state = {
        "vocabulary_": Nested(("HierarchicalVocabulary",)),
        "tree_": Nested(("ChowLiuTree",)),
        "training_observations_": Array("bool", ("n_training", "n_words_")),
        "database_features_": Array("bool", ("n_database_", "n_words_")),
        "n_database_": Scalar("int", 1),
        "_sample_seed": Scalar("int", 0),
    }

    def _check_detector(self):
        """The detector model must tell a word's presence from its absence: a word seen no
        more often where it is than where it is not scores every place alike (every match
        the first frame) or, at ``p_z_given_e=0``, as NaN."""
        if not self.p_z_given_not_e < self.p_z_given_e:
            raise ValueError(f"p_z_given_not_e={self.p_z_given_not_e} must be below "
                             f"p_z_given_e={self.p_z_given_e}: the detector must see a word "
                             "more often where it is than where it is not")

    def _spacp_check_state(self):
        """For a loaded model file: vocabulary, tree and observations agree in words."""
        self._check_detector()
        n = self.vocabulary_.n_words_
        if self.tree_.n_features_in_ != n or self.training_observations_.shape[1] != n or \
                self.database_features_.shape[1] != n:
            raise ValueError(f"the vocabulary has {n} words but the Chow-Liu tree has "
                             f"{self.tree_.n_features_in_} and the observations "
                             f"{self.training_observations_.shape[1]}")
        if self.vocabulary_.n_features_in_ != 128:
            raise ValueError("the vocabulary is not one of SIFT descriptors (128 dimensions)")

    _parameter_constraints = {
        "n_words": [IntInterval(2, None, closed="left")],
        "image_width": [IntInterval(0, None, closed="left")],
        "max_keypoints": [IntInterval(1, 2**31 - 1, closed="both")],  # OpenCV takes a C int
        "p_z_given_e": [RealInterval(0, 1, closed="both")],
        "p_z_given_not_e": [RealInterval(0, 1, closed="both")],
        "new_place": [StrOptions({"mean_field", "sampled"})],
        "n_samples": [IntInterval(1, None, closed="left")],
        "lower_info_bound": [RealInterval(0, None, closed="left")],
        "random_state": RANDOM_STATE_CONSTRAINT,
    }

    # random_state=True loaded from files fitted before bools were refused
    _spacp_constraints_before = {"random_state": ["random_state"]}

    def __init__(self, n_words=1024, image_width=320, max_keypoints=300, p_z_given_e=0.39,
                 p_z_given_not_e=0.0, new_place="mean_field", n_samples=3000,
                 lower_info_bound=0.0005, random_state=None):
        self.n_words = n_words
        self.image_width = image_width
        self.max_keypoints = max_keypoints
        self.p_z_given_e = p_z_given_e
        self.p_z_given_not_e = p_z_given_not_e
        self.new_place = new_place
        self.n_samples = n_samples
        self.lower_info_bound = lower_info_bound
        self.random_state = random_state

    def _sift(self, images):
        sift = cv2.SIFT_create(nfeatures=self.max_keypoints)
        out = []
        for i, image in enumerate(images):
            grey = to_uint8(image)
            if grey.ndim == 3:
                grey = cv2.cvtColor(grey if grey.shape[2] == 3 else np.repeat(grey, 3, axis=2),
                                    cv2.COLOR_RGB2GRAY)
            if self.image_width and grey.shape[1] != self.image_width:
                h = max(1, round(grey.shape[0] * self.image_width / grey.shape[1]))
                check_image_pixels(self.image_width, h,  # before OpenCV allocates it
                                   f"image {i} resized to image_width={self.image_width}")
                grey = cv2.resize(grey, (self.image_width, h), interpolation=cv2.INTER_AREA)
            _, desc = sift.detectAndCompute(grey, None)
            out.append(np.zeros((0, 128), np.float32) if desc is None else desc.astype(np.float32))
        return out

    def _observe(self, descriptors):
        Z = np.zeros((len(descriptors), self.vocabulary_.n_words_), bool)
        for i, d in enumerate(descriptors):
            if len(d):
                Z[i, self.vocabulary_.predict(d)] = True
        return Z

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None, training_images=None):
        """Learn vocabulary and tree (from ``training_images``, else ``X``); store ``X``.

        Parameters
        ----------
        X : list of images
            The database.
        y : ignored
        training_images : list of images, optional

        Returns
        -------
        self
        """
        self._check_detector()
        database, _ = check_images(X, "X")
        train = database if training_images is None else check_images(training_images, "training_images")[0]
        if len(train) < 2:  # the Chow-Liu tree's co-occurrences need two observations
            what = "X (the database, also the training images)" if training_images is None \
                else "training_images"
            raise ValueError(f"{what} holds {len(train)} image: FAB-MAP learns its Chow-Liu "
                             "tree from at least 2")
        train_desc = self._sift(train)
        stacked = np.concatenate([d for d in train_desc if len(d)] or [np.zeros((0, 128), np.float32)])
        if len(stacked) < 2:
            raise ValueError("SIFT found fewer than 2 keypoints in the training images")
        rs = check_random_state(self.random_state)
        self.vocabulary_ = HierarchicalVocabulary(
            n_words=self.n_words, depth=2, random_state=rs.randint(2**31 - 1)).fit(stacked)
        self.training_observations_ = self._observe(train_desc)
        self.tree_ = ChowLiuTree(self.lower_info_bound).fit(self.training_observations_)
        self._sample_seed = rs.randint(2**31 - 1)
        self.database_features_ = self._observe(train_desc if training_images is None else self._sift(database))
        self.n_database_ = len(database)
        return self

    _feature_parameters = ("image_width", "max_keypoints")

    def _features(self, images):
        check_is_fitted(self, "vocabulary_")
        return self._observe(self._sift(images))

    def log_posterior(self, query_features):
        """The log P(place | query) over ``[new place, database places]``: (n_query, 1 + n_db).

        Parameters
        ----------
        query_features : ndarray of bool, shape (n_query, n_words)

        Returns
        -------
        ndarray
        """
        self._check_detector()  # set_params can change it after fit
        query_features = self._check_query_features(query_features)
        ll, ll_new = fabmap_log_likelihood(query_features, self.database_features_, self.tree_,
                                           self.p_z_given_e, self.p_z_given_not_e)
        if self.new_place == "sampled":
            n = int(self.n_samples)
            # bytes, counted first: the picks (int64) and their observations, as bool and
            # as the float64 copy the likelihood multiplies
            size = n * (8 + 9 * self.vocabulary_.n_words_)
            if size > 2**30:
                raise ValueError(f"n_samples={self.n_samples} of {self.vocabulary_.n_words_} "
                                 f"words would take {size / 2**30:,.1f} GiB of sampled "
                                 "observations, past the 1 GiB spacp makes; sample fewer "
                                 "(openFABMAP's default: 3,000)")
            rng = np.random.default_rng(self._sample_seed)
            pick = rng.integers(0, len(self.training_observations_), self.n_samples)
            samples = self.training_observations_[pick]
            # the queries' likelihoods against every sample (and logsumexp's exp of them),
            # a block of queries at a time: at most 256 MiB whatever the number of queries
            step = max(1, 2**28 // (16 * n))
            ll_new = np.concatenate([
                logsumexp(fabmap_log_likelihood(query_features[a:a + step], samples,
                                                self.tree_, self.p_z_given_e,
                                                self.p_z_given_not_e)[0], axis=1)
                for a in range(0, len(query_features), step)]) - np.log(self.n_samples)
        joint = np.concatenate([ll_new[:, None], ll], axis=1)
        post = np.exp(joint - logsumexp(joint, axis=1, keepdims=True))
        post = 0.99 * post + 0.01 / joint.shape[1]
        return np.log(post)

    def similarity(self, query_features):
        """The posterior probability of every database place, (n_query, n_database)."""
        return np.exp(self.log_posterior(query_features)[:, 1:])
