"""SeqSLAM on a live stream: one query frame at a time, in bounded time and memory.

:class:`OnlineSeqSLAM` is :class:`~spacp.place_recognition.SeqSLAM` (OpenSeqSLAM) computed
column by column. A query's column of differences depends only on the query (and, along
the queries axis, on its R/2 neighbours), and a centred trajectory over the ds + 1 columns
around it; so the matcher holds a ring of the last columns and decides a query as soon as
the columns it needs are in. The one global quantity of the batch, the minimum of the
whole enhanced matrix subtracted before the trajectory sums, is replaced by a fixed bound
(see :class:`OnlineSeqSLAM`, Notes).
"""

import math
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from sklearn.utils._param_validation import StrOptions
from sklearn.utils.validation import check_is_fitted

from .._model_format import Array, Transient
from .._parallel import n_threads
from .._validation import check_image, validate_fitted_params
from . import _online_kernels as _k
from .base import Matches
from .seqslam import (
    SeqSLAM,
    _lonely_queries,
    _no_second_best,
    _shortest_database,
    _velocity_range,
    _window_covers_database,
    velocity_offsets,
)

__all__ = ["OnlineMatches", "OnlineSeqSLAM"]


@dataclass(frozen=True)
class OnlineMatches:
    """The queries decided by one call of :class:`OnlineSeqSLAM`.

    Attributes
    ----------
    query : ndarray of int, shape (n,)
        Query numbers (0 for the stream's first frame), increasing.
    index : ndarray of int, shape (n,)
        The database frame of each query; -1 where the query has no candidate (as
        :class:`~spacp.place_recognition.Matches`: the first and last frames of a stream,
        a query whose trajectories all leave the database).
    score : ndarray of float, shape (n,)
        ``-ratio``, higher is better (NaN where no candidate).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import OnlineMatches
    >>> m = OnlineMatches(np.array([7]), np.array([12]), np.array([-0.4]))
    >>> len(m), m.n_candidates
    (1, 1)
    >>> len(OnlineMatches.empty())
    0
    """

    query: np.ndarray
    index: np.ndarray
    score: np.ndarray

    @classmethod
    def empty(cls):
        """Nothing decided."""
        return cls(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0))

    @classmethod
    def concatenate(cls, parts):
        """One value from several, in order (e.g. every ``update`` and ``finish``)."""
        parts = list(parts)
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f) for p in parts])
                     for f in ("query", "index", "score")))

    def __len__(self):
        return len(self.query)

    @property
    def n_candidates(self):
        """Queries that have a candidate."""
        return int(np.sum(self.index >= 0))


_POOLS = {}


def _pool(n):
    """A thread pool of n threads, made once per process (the kernels release the GIL; a
    forked child makes its own: its parent's threads do not exist in it)."""
    key = (os.getpid(), n)
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(n, thread_name_prefix="spacp-online")
    return _POOLS[key]


class OnlineSeqSLAM(SeqSLAM):
    """SeqSLAM on a stream: fitted on a database, fed one query frame at a time.

    The parameters, their defaults and the features are :class:`SeqSLAM`'s; ``update``
    returns the queries each new frame decides, with the database frames and the scores
    the batch ``SeqSLAM(...).fit(database).predict(queries)`` gives them (see Notes for
    the score).

    Parameters
    ----------
    image_size, patch_size, ds, vmin, vmax, contrast_window, match_window, chunk_size, \
enhance, n_jobs
        As :class:`SeqSLAM` (``chunk_size`` is unused: a stream is one column at a time;
        ``n_jobs`` threads share every frame's database rows).
    trajectory : {"centred", "trailing"}, default="centred"
        ``"centred"`` is OpenSeqSLAM's: query t's trajectories run over the frames
        ``t - ds/2 .. t + ds/2`` (ds made even) and its match is ``s* + ds/2``; it is
        decided ``ds/2`` frames after it arrived, with the batch's answer. ``"trailing"``
        (Milford and Wyeth's causal search): the trajectories end at the newest frame, over
        ``t - ds .. t``, the match is the database frame the best trajectory reaches at t
        (``s* + floor(ds * v*)``), decided at once; a different answer from the batch's
        (the first ds frames have none).

    Attributes
    ----------
    database_features_ : ndarray of uint8, shape (n_database, n_pixels)
        The database's patch-normalised thumbnails (for a translated map: the predicted
        database's); the whole fitted state with ``n_database_``,
        ``feature_settings_`` and ``frame_shape_``.
    n_database_ : int
    feature_settings_ : dict
        ``image_size`` and ``patch_size`` of the fit.
    frame_shape_ : ndarray of int64, shape (2,) or (3,)
        The shape every database frame had, which every streamed frame must have (empty:
        the database's frames differ in size, any size is accepted).
    latency_ : int
        Frames between a query's arrival and its decision: ``ds/2`` centred (0
        trailing), plus ``contrast_window // 2`` when the enhancement runs along the
        queries (``"queries"``, ``"both"``), whose window needs the next R/2 frames.
    n_seen_ : int
        Frames fed since ``fit`` or ``reset``.

    Notes
    -----
    **The score.** The batch subtracts the minimum of the whole enhanced matrix, over
    every query, before summing the trajectories, and its ratio ``best / second`` depends
    on that shift: a stream cannot know it. OnlineSeqSLAM subtracts instead the lowest
    value an enhanced entry can take, ``-(w - 1) / sqrt(w)`` for the window of
    ``w = min(2 * (contrast_window // 2) + 1, n)`` frames (``n``: the database's frames
    along the database, the contrast window along the queries): the z-score of one of w
    samples with ddof=1 is never below it, so every entry is >= 0 as in the batch, and the
    score of a query depends on nothing but its own trajectories, not on the stream's
    history. The best start, and so every match, is the batch's (a shift of every
    entry changes each trajectory sum by the same ``(ds + 1) * shift``; the two can
    differ only where two starts tie to the last bit); the ratio differs from the
    batch's as far as the matrix's actual minimum lies above the bound: any window of ten
    alike frames and one different one reaches it, and on the real Nordland route the
    scores agree to 4 decimals along either axis (up to 0.02 with ``"both"``), max F
    identical (docs/place_recognition.md).

    **Bounded memory.** The matcher holds the database's features, a ring of the last
    ``ds + 1`` enhanced columns (float64, ``n_database + pad`` rows) and, along the
    queries, of the last ``contrast_window + 1`` columns of differences (float32, float64
    past 65,793 pixels a thumbnail): memory O(n_database x ds), whatever the length of
    the stream (:meth:`stream_nbytes`). Parameters whose rings would take more than 1 GiB
    or 16 times the map's features are refused before any is made (by ``fit``, ``reset``
    and loading a model file alike).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.place_recognition import OnlineMatches, OnlineSeqSLAM, SeqSLAM
    >>> rng = np.random.default_rng(0)
    >>> frames = rng.integers(0, 256, (40, 32, 64), dtype=np.uint8)
    >>> noisy = np.clip(frames + rng.integers(-20, 20, frames.shape), 0, 255).astype(np.uint8)
    >>> online = OnlineSeqSLAM(ds=4).fit(list(frames))
    >>> online.latency_
    2
    >>> [len(online.update(f)) for f in noisy[:4]]   # query 0 is decided at frame 2
    [0, 0, 1, 1]
    >>> rest = online.update_many(list(noisy[4:]))
    >>> tail = online.finish()                        # the last ds/2 queries
    >>> m = OnlineMatches.concatenate([rest, tail])
    >>> batch = SeqSLAM(ds=4).fit(list(frames)).predict(list(noisy))
    >>> bool((m.index == batch.index[2:]).all())
    True
    """

    #: the model-file schema (docs/model-format.md): SeqSLAM's database, the frame shape;
    #: the stream's state is never stored (made again by ``reset`` on loading)
    _spacp_state = {
        **SeqSLAM._spacp_state,
        "frame_shape_": Array("int64", ("frame_ndim",), 0),
        **{key: Transient() for key in (
            "_ds", "_offs", "_half", "_across", "_lag", "_h", "_no_match", "_warned_lonely",
            "_pad", "_db", "_dd", "_win", "_sad", "_work", "_offset", "_n_enhanced",
            "_n_decided", "_finished", "_params", "n_seen_", "latency_")},
    }

    _parameter_constraints = {
        **SeqSLAM._parameter_constraints,
        "trajectory": [StrOptions({"centred", "trailing"})],
    }

    def __init__(self, image_size=(32, 64), patch_size=8, ds=10, vmin=0.8, vmax=1.2,
                 contrast_window=10, match_window=10, chunk_size=512, enhance="database",
                 n_jobs=None, trajectory="centred"):
        super().__init__(image_size=image_size, patch_size=patch_size, ds=ds, vmin=vmin,
                         vmax=vmax, contrast_window=contrast_window,
                         match_window=match_window, chunk_size=chunk_size, enhance=enhance,
                         n_jobs=n_jobs)
        self.trajectory = trajectory

    # ----------------------------------------------------------------------- fitting
    def fit(self, X, y=None):
        """Store the database (the map): its features are computed once.

        Parameters
        ----------
        X : list of images
            The database frames in route order (for the paper's deployment: the database
            translated once by SP-ACP into the stream's condition).
        y : ignored

        Returns
        -------
        self
        """
        super().fit(X, y)
        if getattr(X, "image_shape", None) is not None:  # a folder: one size throughout
            shapes = {tuple(X.image_shape)}
        else:
            shapes = {tuple(np.shape(im)) for im in (X if not isinstance(X, np.ndarray)
                                                       or X.ndim == 4 else [X])}
        self.frame_shape_ = np.array(shapes.pop() if len(shapes) == 1 else (), np.int64)
        self._check_map()
        self.reset()  # warns when no query can have a match
        return self

    def _why_no_match(self):
        """Why no query can ever have a match against this database (its trajectories are
        all longer than it, or no start has a second best), or None."""
        _, shortest = _shortest_database(self, centred=self.trajectory == "centred")
        n_ref = len(self.database_features_)
        if n_ref < shortest:
            return (f"ds={self.ds} needs trajectories over at least {shortest} database "
                    f"frames, but the database has {n_ref}: no query can ever have a match")
        return _no_second_best(self, n_ref, centred=self.trajectory == "centred")

    @classmethod
    def from_matcher(cls, matcher, **params):
        """An OnlineSeqSLAM on a fitted :class:`SeqSLAM`'s database (no features computed
        again), with its parameters unless ``params`` change them.

        Parameters
        ----------
        matcher : SeqSLAM
            Fitted.
        **params
            Parameters of the new matcher (e.g. ``trajectory``); ``image_size`` and
            ``patch_size`` must stay those of the features.

        Returns
        -------
        OnlineSeqSLAM

        Examples
        --------
        >>> import numpy as np
        >>> from spacp.place_recognition import OnlineSeqSLAM, SeqSLAM
        >>> db = list(np.random.default_rng(0).integers(0, 256, (20, 32, 64), np.uint8))
        >>> OnlineSeqSLAM.from_matcher(SeqSLAM(ds=4).fit(db)).n_database_
        20
        """
        if not isinstance(matcher, SeqSLAM):
            raise TypeError(f"from_matcher needs a fitted SeqSLAM, got "
                            f"{type(matcher).__name__}")
        check_is_fitted(matcher, "database_features_")
        names = cls().get_params()
        online = cls(**{k: v for k, v in matcher.get_params().items() if k in names})
        online.set_params(**params)
        online._validate_params()
        online._check_feature_settings_of(matcher.feature_settings_)
        online.database_features_ = matcher.database_features_
        online.n_database_ = matcher.n_database_
        online.feature_settings_ = dict(matcher.feature_settings_)
        online.frame_shape_ = np.array(getattr(matcher, "frame_shape_", ()), np.int64)
        online._check_map()
        online.reset()
        return online

    def _check_feature_settings_of(self, fitted):
        for key, value in self._feature_settings().items():
            if tuple(np.atleast_1d(value)) != tuple(np.atleast_1d(fitted[key])):
                raise ValueError(f"{key}={value!r} but the map's features were made with "
                                 f"{key}={fitted[key]!r}")

    def _check_map(self):
        """The settings against the database, once (what the batch checks at match)."""
        if self.vmax < self.vmin:
            raise ValueError(f"vmax={self.vmax} is below vmin={self.vmin}")
        db = self.database_features_
        h, w = (int(v) for v in self.feature_settings_["image_size"])
        if not isinstance(db, np.ndarray) or db.dtype != np.uint8 or db.ndim != 2 \
                or db.shape[1] != h * w:
            what = (f"{db.dtype} array of shape {db.shape}" if isinstance(db, np.ndarray)
                    else type(db).__name__)
            raise ValueError(f"the map's database_features_ is a {what}; expected uint8 "
                             f"(n_database, {h * w}): SeqSLAM's patch-normalised "
                             f"{h}x{w} thumbnails (a map of another matcher?)")
        n_ref = len(db)
        if n_ref < 2:
            raise ValueError(f"OnlineSeqSLAM needs a database of at least 2 frames, got "
                             f"{n_ref}: one row has no spread to enhance")
        wide = _window_covers_database(self, n_ref)
        if wide:
            raise ValueError(wide)

    # ----------------------------------------------------------------- the stream state
    def reset(self):
        """Start a new stream (the map stays); returns self."""
        check_is_fitted(self, "database_features_")
        self.__dict__.pop("_dd", None)  # a refused reset leaves no stream (nor an old map's)
        validate_fitted_params(self)
        self._check_feature_settings()
        self._check_map()
        need = self._stream_bytes()
        limit = max(2**30, 16 * self.database_features_.nbytes)
        if need > limit:  # counted before any is made (a model file's 4.8 KB asked 610 MB)
            raise ValueError(
                f"ds={self.ds}, vmin={self.vmin}, vmax={self.vmax} and contrast_window="
                f"{self.contrast_window} ask for {need / 2**20:,.0f} MB of stream buffers for "
                f"a map of {len(self.database_features_)} frames; a stream keeps at most "
                f"{limit / 2**20:,.0f} MB (1 GiB, or 16 times the map's features)")
        ds, _, offs = velocity_offsets(self.ds, self.vmin, self.vmax)
        n_ref = len(self.database_features_)
        self._ds, self._offs = ds, offs
        self._half = self.contrast_window // 2
        self._across = self.enhance in ("queries", "both")
        self._lag = self._half if self._across else 0  # enhanced column j at frame j + lag
        h = ds // 2 if self.trajectory == "centred" else 0
        self._h = h
        short = self._why_no_match()
        if short:  # on fit, from_matcher, loading and a reset after set_params alike
            warnings.warn(short, UserWarning, stacklevel=3)
        self._no_match = short is not None
        self._warned_lonely = False
        self.latency_ = h + self._lag
        self._pad = int(offs.max()) + 1
        self._db = np.ascontiguousarray(self.database_features_)
        # the rings: enhanced columns (slot j % (ds + 1)), differences (slot j % window)
        self._dd = np.empty((ds + 1, n_ref + self._pad))
        self._win = 2 * self._half + 1
        self._sad = np.empty((self._win if self._across else 1, n_ref), self._sad_dtype())
        self._work = np.empty(n_ref)  # the enhancement's output, the trajectory scores

        def bound(w):  # the lowest z-score (ddof=1) of one of w samples (Samuelson)
            return (w - 1) / math.sqrt(w)

        lows = {"database": bound(min(self._win, n_ref)), "queries": bound(self._win)}
        lows["both"] = 0.5 * (lows["database"] + lows["queries"])
        self._offset = -lows[self.enhance]  # the lowest enhanced value (Notes)
        self.n_seen_ = 0
        self._n_enhanced = 0  # enhanced columns in the ring so far (0 .. n_seen_)
        self._n_decided = 0
        self._finished = False
        self._params = self.get_params()  # the rings are shaped for these
        return self

    def stream_nbytes(self):
        """Bytes the matcher holds beyond the database's features for the stream (its
        rings and buffers): constant, whatever the stream's length.

        Returns
        -------
        int
        """
        check_is_fitted(self, "database_features_")
        return int(sum(a.nbytes for a in (self._dd, self._sad, self._work, self._offs)))

    def _check_frame(self, frame, ahead=0):
        t = self.n_seen_ + ahead  # the frame's number in the stream
        frame = check_image(frame, t, kind="frame")  # named as the shape check names it
        expected = tuple(int(v) for v in self.frame_shape_)
        if expected and frame.shape != expected:
            what = ("a different number of channels" if frame.shape[:2] == expected[:2]
                    else "a different size")
            raise ValueError(f"frame {t} has shape {frame.shape} but the map's frames have "
                             f"shape {expected} ({what}): stream frames from the camera the "
                             "map was made for")
        return frame

    # ------------------------------------------------------------------- one column
    def _threads(self, kernel, n, *args):
        """kernel(*args, r0, r1) over blocks of the n rows, in threads."""
        k = n_threads(self.n_jobs)
        if k <= 1 or n < 4096:
            kernel(*args, 0, n)
            return
        step = -(-n // k)
        futures = [_pool(k).submit(kernel, *args, r0, min(n, r0 + step))
                   for r0 in range(0, n, step)]
        for f in futures:
            f.result()

    def _add_features(self, q):
        """One query's features in: its differences, and every enhanced column they
        complete; returns what is decided."""
        n_ref, p = self._db.shape
        if q.shape != (p,) or q.dtype != np.uint8:  # never a kernel past its arrays' ends
            raise ValueError(f"query features of shape {q.shape} ({q.dtype}); the map's are "
                             f"({p},) uint8")
        j = self.n_seen_
        slot = self._sad[j % len(self._sad)]
        self._threads(_k.sad_column, n_ref, self._db, q, slot)
        self.n_seen_ += 1
        if not self._across:
            self._enhance(j)
        elif j >= self._half:
            self._enhance(j - self._half)
        return self._decide(final=False)

    def _enhance(self, j):
        """The enhanced column of query j into the ring (its differences are in)."""
        n_ref = len(self._db)
        col = self._dd[j % (self._ds + 1)]
        if self.enhance in ("database", "both"):
            sad = self._sad[j % len(self._sad)]
            self._threads(_k.enhance_column, n_ref, sad, self._half, col[:n_ref])
        if self._across:
            a, b = max(0, j - self._half), min(self.n_seen_ - 1, j + self._half)
            slots = np.arange(a, b + 1) % len(self._sad)
            along = self._work if self.enhance == "both" else col[:n_ref]
            self._threads(_k.enhance_across, n_ref, self._sad, slots, j - a, along)
            if self.enhance == "both":
                col[:n_ref] += along
                col[:n_ref] *= 0.5
        _k.ready_column(col, self._offset, n_ref)
        self._n_enhanced = j + 1

    def _decide(self, final):
        """The queries whose columns are all in (at the end of the stream: every query)."""
        n = self.n_seen_ if final else self._n_enhanced - self._h
        queries, index, score = [], [], []
        for j in range(self._n_decided, max(self._n_decided, n)):
            queries.append(j)
            i, s = self._search_query(j)
            index.append(i)
            score.append(s)
        self._n_decided = max(self._n_decided, n)
        if not queries:
            return OnlineMatches.empty()
        return OnlineMatches(np.array(queries, np.int64), np.array(index, np.int64),
                             np.array(score))

    def _search_query(self, j):
        """(database frame, score) of query j, from the ring's columns."""
        ds, h = self._ds, self._h
        first = j - (h if self.trajectory == "centred" else ds)  # the first column
        if first < 0 or first + ds >= self._n_enhanced or self._no_match:
            return -1, np.nan
        slots = (first + np.arange(ds + 1)) % (ds + 1)
        n_ref = len(self._db)
        S = self._work
        self._threads(_k.trajectories_column, n_ref, self._dd, slots, self._offs, S)
        if self.trajectory == "centred":  # only starts reported inside the database (as
            S = S[:n_ref - self._h]  # SeqSLAM.match; a map of ds/2 frames or fewer is
            # _no_match's); at vmin >= 0.5 the others are +inf
        best = int(np.argmin(S))  # the first minimum, as MATLAB's min
        best_val = S[best]
        half = self.match_window // 2
        outside = np.concatenate([S[:max(0, best - half)], S[best + half + 1:]])
        second = outside.min() if len(outside) else np.inf
        if np.isfinite(best_val) and np.isinf(second):  # no second best, no ratio (it
            if not self._warned_lonely:  # was 0, the most confident score): once a stream
                self._warned_lonely = True
                warnings.warn(_lonely_queries(self, f"query {j} has", n_ref,
                                              self.trajectory == "centred")
                              + " (said once a stream)", UserWarning, stacklevel=4)
            return -1, np.nan
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = best_val / second
        if not np.isfinite(best_val) or np.isnan(ratio):
            return -1, np.nan
        if self.trajectory == "centred":
            return best + h, -float(ratio)
        # trailing: the frame the best trajectory reaches at the newest column
        rows = best + self._offs
        sums = self._dd[slots[0], rows[:, 0]].copy()
        for t in range(1, ds + 1):
            sums += self._dd[slots[t], rows[:, t]]
        k = int(np.flatnonzero(sums == best_val)[0])
        return int(rows[k, ds]), -float(ratio)

    # ------------------------------------------------------------------- the public API
    def _features_of(self, frames):
        return np.ascontiguousarray(self._features(frames), dtype=np.uint8)

    def update(self, frame):
        """Feed the next query frame.

        Parameters
        ----------
        frame : ndarray
            One image of the map's frame shape.

        Returns
        -------
        OnlineMatches
            The queries this frame decides (with the default centred trajectories: query
            ``t - latency_`` once frame t is in; empty before).
        """
        self._check_stream()
        if (isinstance(frame, (list, tuple)) and frame and all(
                isinstance(f, np.ndarray) and f.ndim >= 2 for f in frame)) or (
                isinstance(frame, np.ndarray) and (frame.ndim == 4 or (
                    len(self.frame_shape_) and frame.shape[1:] == tuple(
                        int(v) for v in self.frame_shape_)))):
            raise ValueError(f"update takes one frame, got {len(frame)} frames: pass them "
                             "to update_many()")
        frame = self._check_frame(frame)
        return self._add_features(self._features_of([frame])[0])

    def update_many(self, frames):
        """Feed several frames in order: the same as ``update`` on each, in one value.

        Parameters
        ----------
        frames : list of images, an (n, H, W[, C]) array, or any iterable of images
            Every frame is checked before any is fed: a frame that is refused raises a
            ValueError naming it and leaves the stream as it was. An iterator is read to
            its end first (for an endless camera, call :meth:`update` on each frame).

        Returns
        -------
        OnlineMatches
        """
        self._check_stream()
        if (isinstance(frames, np.ndarray) and frames.ndim < 3) or (
                isinstance(frames, np.ndarray) and len(self.frame_shape_)
                and frames.shape == tuple(int(v) for v in self.frame_shape_)):
            raise ValueError(f"update_many takes a sequence of frames, got one array of shape "
                             f"{frames.shape}: pass one frame to update()")
        if isinstance(frames, (str, bytes)) or not (
                isinstance(frames, np.ndarray) or hasattr(frames, "__iter__")):
            raise TypeError(f"update_many takes a sequence of frames (a list, a generator, "
                            f"an (n, H, W[, C]) array), got {type(frames).__name__}")
        if not isinstance(frames, np.ndarray) and not hasattr(frames, "__getitem__"):
            frames = list(frames)  # a generator, say: consumed once
        # every frame checked before any is fed: a bad frame leaves the stream as it was
        # (no frame half fed, no decided query lost with the exception)
        checked = [self._check_frame_at(frames[i], i) for i in range(len(frames))]
        parts = []
        for c in range(0, len(checked), 256):
            for q in self._features_of(checked[c:c + 256]):
                parts.append(self._add_features(q))
        return OnlineMatches.concatenate(parts)

    def _check_frame_at(self, frame, i):
        try:
            return self._check_frame(frame, ahead=i)
        except ValueError as exc:
            raise ValueError(f"frames[{i}]: {exc}") from None

    def _check_stream(self):
        check_is_fitted(self, "database_features_")
        if not hasattr(self, "_dd"):  # fitted state restored without the stream's
            self.reset()
        if self._finished:
            raise ValueError("the stream was finished: call reset() to start another")
        changed = [k for k, v in self.get_params().items() if self._params.get(k) != v]
        if changed:
            raise ValueError(f"{', '.join(changed)} changed since the stream started: call "
                             "reset() to start a stream with the new parameters")

    def finish(self):
        """End the stream: the queries still waiting for frames that will not come.

        The last ``latency_`` queries are decided as the batch decides the end of a
        sequence (windows clipped at the last frame; centred trajectories need frames
        past the end, so the last ds/2 queries have no candidate). Call :meth:`reset` to
        start another stream.

        Returns
        -------
        OnlineMatches
        """
        self._check_stream()
        if self.n_seen_ == 0:
            raise ValueError("the stream held no frame: feed frames with update() before "
                             "finish()")
        if self._across and self.n_seen_ < 2:
            raise ValueError(f"enhance={self.enhance!r} normalises along the queries, which "
                             f"needs at least 2 frames, got {self.n_seen_}")
        parts = []
        if self._across:  # the last columns, their windows clipped at the last frame
            for j in range(self._n_enhanced, self.n_seen_):
                self._enhance(j)
                parts.append(self._decide(final=False))  # before the ring moves on
        if self.n_seen_ < self._ds + 1:
            warnings.warn(f"ds={self.ds} needs trajectories over {self._ds + 1} frames, but "
                          f"the stream held {self.n_seen_}: no query has a match",
                          UserWarning, stacklevel=2)
        parts.append(self._decide(final=True))
        self._finished = True
        return OnlineMatches.concatenate(parts)

    def match(self, query_features):
        """:meth:`~spacp.place_recognition.PlaceMatcher.predict` from precomputed query
        features: the queries streamed through a fresh copy of this matcher (this one's
        stream is left as it is), every query's decision gathered into
        :class:`~spacp.place_recognition.Matches`, so that the evaluation tools
        (``spacp.metrics.aligned_evaluation``, the scorer) measure the
        online answer, ``trajectory`` and score included (``decision_function`` stays
        the batch's similarity of centred trajectories)."""
        import copy  # stdlib, only for predict's copy

        query_features = self._check_query_features(query_features)
        if len(query_features) == 0:
            raise ValueError("no query: a stream of zero frames")
        stream = copy.copy(self).reset()
        parts = [stream._add_features(q) for q in query_features]
        parts.append(stream.finish())
        m = OnlineMatches.concatenate(parts)
        return Matches(m.index, m.score)

    #: the stream's state, made again by reset(): never saved with the map
    _stream_attributes = tuple(k for k, f in _spacp_state.items() if isinstance(f, Transient))

    def __getstate__(self):
        """Only the parameters and the fitted state are saved (the stream's rings are
        made again on loading)."""
        state = super().__getstate__()
        return {k: v for k, v in state.items() if k not in self._stream_attributes}

    def _spacp_check_state(self):
        """A loaded map: SeqSLAM's checks, the frame shape, then a fresh stream."""
        super()._spacp_check_state()
        shape = self.frame_shape_
        if shape.ndim != 1 or len(shape) not in (0, 2, 3) or (len(shape) and (
                shape[:2].min() < 2 or (len(shape) == 3 and shape[2] not in (1, 3)))):
            raise ValueError(f"frame_shape_ {shape.tolist()} is not the shape of an image "
                             "((H, W) or (H, W, 1 or 3), or empty)")
        self._check_map()
        self.reset()

    def _stream_bytes(self):
        """The bytes :meth:`reset` allocates for a stream, counted from the parameters
        alone (the velocity set, the rings of enhanced columns and of differences), without
        making any of them."""
        ds, move_min, n_v = _velocity_range(self.ds, self.vmin, self.vmax)
        pad = int(np.floor(ds * ((move_min + (n_v - 1)) / ds))) + 1  # the largest offset + 1
        n_ref = len(self.database_features_)
        win = 2 * (int(self.contrast_window) // 2) + 1
        across = self.enhance in ("queries", "both")
        return (8 * n_v * (ds + 1) + 8 * (ds + 1) * (n_ref + pad)
                + np.dtype(self._sad_dtype()).itemsize * (win if across else 1) * n_ref
                + 8 * n_ref)

    def __setstate__(self, state):
        super().__setstate__(state)
        if "database_features_" in state:
            self.reset()
