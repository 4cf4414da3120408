"""The protocol every experiment shares: conditions, the split, the default predictor, and
matching with a precision-recall curve."""

import numbers
import time

import numpy as np
from sklearn.base import clone

from ..datasets.sequence import AlignedDataset
from ..descriptors import SuperpixelDescriptor
from ..dictionary import TranslationDictionary
from ..predictor import AppearanceChangePredictor
from ..segmentation import SuperpixelSegmenter
from ..vocabulary import HierarchicalVocabulary

# the paper's frames: Table II's 1,000 superpixels and 10,000 words are meant for these
_PAPER_PIXELS = 854 * 480
_DESCRIPTORS_PER_WORD = 90  # the paper: ~900,000 training descriptors for 10,000 words


def check_dataset(dataset, source, target):
    """The (source, target) condition names, checked against the dataset."""
    if not isinstance(dataset, AlignedDataset):
        raise TypeError(
            "dataset must be an AlignedDataset (spacp.datasets.make_route, load_aligned or "
            f"load_nordland), got {type(dataset).__name__}")
    if target not in dataset.conditions:
        raise ValueError(f"target condition {target!r} is not in the dataset "
                         f"(it has {list(dataset.conditions)})")
    if source is None:
        others = [c for c in dataset.conditions if c != target]
        if not others:
            raise ValueError(f"the dataset has only the condition {target!r}; a source "
                             "condition is needed")
        source = "spring" if "spring" in others else others[0]
    if source not in dataset.conditions:
        raise ValueError(f"source condition {source!r} is not in the dataset "
                         f"(it has {list(dataset.conditions)})")
    if source == target:
        raise ValueError(f"source and target are both {source!r}")
    return source, target


def split(n_frames, train, gap=0):
    """(training slice, test slice): the first ``train`` frames (a count, or a fraction of
    the frames), ``gap`` frames left out, the rest for testing."""
    if isinstance(train, numbers.Real) and not isinstance(train, numbers.Integral):
        if not 0 < train < 1:
            raise ValueError(f"train as a fraction must be in (0, 1), got {train}")
        n_train = int(round(train * n_frames))
    elif isinstance(train, numbers.Integral):
        n_train = int(train)
    else:
        raise TypeError(f"train must be a number of frames or a fraction, got {train!r}")
    if not isinstance(gap, numbers.Integral) or gap < 0:
        raise ValueError(f"gap must be a non-negative number of frames, got {gap!r}")
    if n_train < 2 or n_frames - n_train - gap < 2:
        raise ValueError(
            f"cannot split {n_frames} frames into {n_train} for training, a gap of {gap} and "
            "at least 2 for testing")
    return slice(0, n_train), slice(n_train + gap, n_frames)


def default_predictor(image_shape, n_train, random_state=0, **kwargs):
    """The paper's Table II predictor, scaled to the frames at hand.

    At the paper's 854x480 (and larger) it is Table II as it stands: 1,000 SLIC
    superpixels, 10,000 words, all translations. Smaller frames keep superpixels of at least
    64 pixels (1,000 at most), and the word count keeps the paper's ratio of about 90
    training descriptors per word: the largest ``b ** 4`` (depth 4) within it, from
    ``3 ** 4 = 81`` to ``10 ** 4 = 10,000``.

    Parameters
    ----------
    image_shape : tuple
        ``(H, W)`` or ``(H, W, C)`` of the frames.
    n_train : int
        The number of training pairs.
    random_state : int or None, default=0
    **kwargs
        Further parameters of :class:`~spacp.AppearanceChangePredictor` (``n_jobs``,
        ``memory``, ``verbose``).

    Returns
    -------
    AppearanceChangePredictor

    Examples
    --------
    >>> from spacp.experiments import default_predictor
    >>> p = default_predictor((480, 854), n_train=900).get_params()
    >>> p["segmenter__n_segments"], p["vocabulary__n_words"]
    (1000, 10000)
    >>> p = default_predictor((32, 64), n_train=600).get_params()
    >>> p["segmenter__n_segments"], p["vocabulary__n_words"]
    (32, 81)
    """
    h, w = int(image_shape[0]), int(image_shape[1])
    n_segments = int(min(1000, max(8, (h * w) // 64)))
    budget = n_train * n_segments / _DESCRIPTORS_PER_WORD
    branching = max(3, min(10, int(np.floor(budget ** 0.25 + 1e-9))))
    return AppearanceChangePredictor(
        segmenter=SuperpixelSegmenter(n_segments=n_segments),
        descriptor=SuperpixelDescriptor(),
        vocabulary=HierarchicalVocabulary(n_words=branching ** 4, depth=4),
        dictionary=TranslationDictionary(mass=1.0),
        random_state=random_state, **kwargs)


def prepare_predictor(predictor, dataset, train_slice, random_state, memory, n_jobs, verbose):
    """A clone of ``predictor`` (or the default one) with the run's memory, jobs and
    verbosity."""
    if predictor is None:
        predictor = default_predictor(dataset.image_shape, train_slice.stop - train_slice.start,
                                      random_state=random_state)
    elif not isinstance(predictor, AppearanceChangePredictor):
        raise TypeError(f"predictor must be an AppearanceChangePredictor, got "
                        f"{type(predictor).__name__}")
    predictor = clone(predictor)
    params = {"verbose": verbose}
    if memory is not None:
        params["memory"] = memory
    if n_jobs is not None:
        params["n_jobs"] = n_jobs
    return predictor.set_params(**params)


def fit_timed(predictor, X, y):
    t = time.perf_counter()
    predictor.fit(X, y)
    return time.perf_counter() - t


def row_metrics(c):
    return {"max_f": float(c.max_f_score()), "recall_at_100": float(c.recall_at_precision(1.0))}


def predictor_info(predictor):
    """The predictor's own parameters worth reporting (not the estimators themselves)."""
    keep = ("segmenter__n_segments", "segmenter__compactness", "segmenter__backend",
            "vocabulary__n_words", "vocabulary__depth", "dictionary__mass",
            "descriptor__include_y", "random_state")
    params = predictor.get_params()
    return {k: params[k] for k in keep if k in params}
