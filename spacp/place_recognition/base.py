"""The matcher API shared by every place recogniser."""

from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, _fit_context
from sklearn.utils.validation import check_is_fitted

from .._display import matches_html
from .._ground_truth import warn_if_tied
from .._model_format import Array, Scalar, Value
from .._parallel import parallel_map
from .._validation import check_images, validate_fitted_params

__all__ = ["Matches", "PlaceMatcher"]


@dataclass(frozen=True)
class Matches:
    """The best database match of every query.

    Attributes
    ----------
    index : ndarray of int, shape (n_query,)
        Database index of every query's match; -1 where the query has no candidate.
    score : ndarray of float, shape (n_query,)
        Confidence of the match, higher is better (NaN where no candidate); what the
        precision-recall sweep thresholds.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import Matches
    >>> Matches(np.array([3, -1]), np.array([0.9, np.nan])).n_candidates
    1
    """

    index: np.ndarray
    score: np.ndarray

    @property
    def n_candidates(self):
        """Queries that have a candidate."""
        return int(np.sum(~np.isnan(self.score)))

    def _repr_html_(self):
        """A compact summary for notebooks: counts, the score range, the first matches."""
        return matches_html(self)


def _as_tuple(value):
    return tuple(value) if isinstance(value, (list, tuple)) else value


def _features_of_chunk(matcher, images):
    return matcher._features(list(images))


class PlaceMatcher(BaseEstimator):
    """Base class of the place recognisers: a database of images, queries matched into it.

    Subclasses implement ``_features(images) -> features`` and
    ``similarity(query_features) -> (n_query, n_database)`` (higher = more similar).
    ``fit`` computes the database's features once; ``transform`` gives features, so that
    searches over parameters of a later stage need not recompute them.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import PlaceMatcher
    >>> class MeanMatcher(PlaceMatcher):   # the brightness of every image
    ...     _parameter_constraints = {}
    ...     def _features(self, images):
    ...         return np.array([im.mean() for im in images])
    ...     def similarity(self, q):
    ...         return -np.abs(q[:, None] - self.database_features_[None, :])
    >>> m = MeanMatcher().fit([np.full((4, 4), v, np.uint8) for v in (10, 90, 200)])
    >>> m.predict([np.full((4, 4), 95, np.uint8)]).index.tolist()
    [1]
    """

    #: parameters that shape the features; changing one after ``fit`` needs a new ``fit``
    _feature_parameters = ()

    @staticmethod
    def _database_state(dtype):
        """The model-file schema of a matcher whose fitted state is its database (the
        features of every database image, rows in route order) and the settings that
        shaped them: a subclass's ``_spacp_state``."""
        return {"database_features_": Array(dtype, ("n_database_", "n_features")),
                "n_database_": Scalar("int", 1),
                "feature_settings_": Value()}

    def _spacp_check_state(self):
        """For a loaded model file: the settings are the parameters', and the database
        features are what ``transform`` gives (columns and dtype)."""
        if not isinstance(getattr(self, "feature_settings_", None), dict) or \
                set(self.feature_settings_) != set(self._feature_settings()):
            raise ValueError(f"feature_settings_ must be a dict of "
                             f"{sorted(self._feature_settings())}")
        self._check_feature_settings()
        self._check_database_columns()

    def _check_database_columns(self):
        """The database's columns against ``_feature_columns()`` (computed from the
        parameters, never from an image: a tampered size allocates nothing)."""
        columns = getattr(self, "_feature_columns", None)
        if columns is None:
            return
        db = self.database_features_
        if db.ndim != 2 or db.shape[1] != columns():
            raise ValueError(f"database_features_ has shape {db.shape}; these parameters "
                             f"give {columns()} feature columns")

    def _feature_settings(self):
        return {k: getattr(self, k) for k in self._feature_parameters}

    def _check_feature_settings(self):
        """The parameters that shape the features are those of ``fit`` (else the query
        features could not be compared with the database's)."""
        fitted = getattr(self, "feature_settings_", None)
        if fitted is None:
            return
        for key, value in self._feature_settings().items():
            if _as_tuple(value) != _as_tuple(fitted[key]):
                raise ValueError(f"{key}={value!r} but the database was fitted with "
                                 f"{key}={fitted[key]!r}: call fit again after changing it")

    def _check_query_features(self, query_features, name="query_features"):
        """Query features as the database's: a 2-D array with the database's number of
        columns and a compatible dtype, so that no kernel is reached with arrays it would
        overrun."""
        check_is_fitted(self, "database_features_")
        db = self.database_features_
        if not hasattr(query_features, "shape") or not hasattr(query_features, "dtype"):
            query_features = np.asarray(query_features)
        if query_features.ndim != db.ndim or query_features.shape[1:] != db.shape[1:]:
            expected = ("n_query",) + db.shape[1:]
            raise ValueError(f"{name} has shape {query_features.shape}; expected "
                             f"({', '.join(map(str, expected))}) features as the database's "
                             "(from transform)")
        kind, db_kind = query_features.dtype.kind, db.dtype.kind
        if kind not in "biuf" or (db_kind in "bu" and kind not in "bu"):
            raise ValueError(f"{name} has dtype {query_features.dtype}; expected the "
                             f"database's {db.dtype} features (from transform)")
        if kind == "f" and not np.isfinite(query_features).all():
            raise ValueError(f"{name} has NaN or inf values")
        if query_features.dtype != db.dtype:
            if db_kind == "u" and query_features.size and (
                    query_features.min() < 0 or query_features.max() > np.iinfo(db.dtype).max):
                raise ValueError(f"{name} has values outside the range of the database's "
                                 f"{db.dtype} features")
            query_features = query_features.astype(db.dtype)
        return np.ascontiguousarray(query_features)

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Store the database: its features are computed once.

        Parameters
        ----------
        X : list of images
            The database (reference) images, in route order.
        y : ignored

        Returns
        -------
        self
        """
        images, _ = check_images(X, "X")
        self.database_features_ = self._chunked_features(images)
        self.n_database_ = len(images)
        self.feature_settings_ = self._feature_settings()
        return self

    def _chunked_features(self, images, chunk=256):
        """Features of chunks of images, so that a long lazy sequence is never all in
        memory (only its features are). A lazy sequence of files or rendered frames, with
        ``n_jobs`` > 1, is loaded and reduced to features in joblib workers."""
        if len(images) <= chunk:
            return self._features(list(images))
        n_jobs = getattr(self, "n_jobs", None)
        starts = range(0, len(images), chunk)
        if n_jobs not in (None, 1) and getattr(images, "loads_cheaply_elsewhere", False):
            parts = parallel_map(_features_of_chunk, ((self, images[c:c + chunk]) for c in starts),
                                 n_jobs)
        else:
            parts = [self._features(list(images[c:c + chunk])) for c in starts]
        return np.concatenate(parts)

    def transform(self, X):
        """The features of images, as the matcher compares them.

        Parameters
        ----------
        X : image or list of images

        Returns
        -------
        ndarray
        """
        validate_fitted_params(self)  # (a file's random_state=True: it mattered to fit)
        self._check_feature_settings()
        images, _ = check_images(X, "X")
        return self._chunked_features(images)

    def decision_function(self, X):
        """Similarity of every query to every database image, higher = more similar.

        Parameters
        ----------
        X : image or list of images (the queries)

        Returns
        -------
        ndarray of float, shape (n_query, n_database)
        """
        check_is_fitted(self, "database_features_")
        return self.similarity(self.transform(X))

    def predict(self, X):
        """The best database match of every query, with its score.

        Parameters
        ----------
        X : image or list of images (the queries)

        Returns
        -------
        Matches
        """
        check_is_fitted(self, "database_features_")
        return self.match(self.transform(X))

    def match(self, query_features):
        """:meth:`predict` from precomputed query features.

        A query whose similarities are all equal (an all-black frame) gets the lowest
        database index, and a :class:`~spacp.metrics.TiedSimilarityWarning` says that its
        match is arbitrary."""
        S = self.similarity(self._check_query_features(query_features))
        warn_if_tied(S)  # an all-black query: its match is the lowest index, arbitrary
        has = ~np.isnan(S).all(axis=1)
        index = np.full(len(S), -1, dtype=np.int64)
        score = np.full(len(S), np.nan)
        index[has] = np.nanargmax(S[has], axis=1)
        score[has] = S[has, index[has]]
        return Matches(index, score)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        return tags
