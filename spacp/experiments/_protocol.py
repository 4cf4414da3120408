"""The protocol every experiment shares: conditions, the split, the default predictor, and
matching with a precision-recall curve."""

import numbers
import time

import cv2
import numpy as np
from sklearn.base import clone

from .._sequence import AlignedDataset
from .._validation import check_image_shape, check_images, is_single_image
from ..datasets.still import still_frames
from ..descriptors import SuperpixelDescriptor
from ..dictionary import TranslationDictionary
from ..metrics import TRANSLATE_WAYS, aligned_evaluation, check_translate
from ..place_recognition import SeqSLAM
from ..predictor import AppearanceChangePredictor
from ..segmentation import SuperpixelSegmenter
from ..vocabulary import HierarchicalVocabulary

# the paper's frames: Table II's 1,000 superpixels and 10,000 words are meant for these
_PAPER_PIXELS = 854 * 480
_DESCRIPTORS_PER_WORD = 90  # the paper: ~900,000 training descriptors for 10,000 words
# small frames: the real-frame sweep's choice at 64x32 (docs/experiments.md)
_SMALL_PIXELS = 64 * 32
_SMALL_PER_SEGMENT = _SMALL_PIXELS / 400  # 400 superpixels of about 5 pixels
_SMALL_MASS = 0.75
# below the paper's frames: three members (vocabulary pairs seeded apart, their paintings
# averaged): one k-means partition is a seed's draw, and averaging three damps it (the
# default's spread over seeds 0.034 -> 0.017 on the worst fold; docs/experiments.md, "The
# default takes three members"); the paper's frames keep Table II's single model
_SMALL_MEMBERS = 3
# below the paper's frames: a soft assignment, every superpixel painted from its 9 nearest
# words (the spread over seeds at 300 and 600 pairs 0.048 and 0.037 -> 0.009 and 0.009;
# at every size on two folds within 0.020 but fold 2 x 600's 0.032, its still frames;
# docs/experiments.md, "The soft default at every training size, on folds 2 and 3"); the
# paper's frames keep Table II's one word a superpixel
_SMALL_NEIGHBORS = 9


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
    """The predictor spacp recommends for frames of this size and this many training pairs.

    At the paper's 854x480 (and larger) it is Table II as it stands: 1,000 SLIC
    superpixels, 10,000 words, all translations. Smaller frames take their setting from the
    sweep on the real Nordland frames (docs/experiments.md, ``benchmarks/bench_real_data.py``):
    at 64x32, 400 superpixels (about 5 pixels each), words at the paper's ratio of about 90
    training descriptors a word (the largest ``b ** 4``, depth 4, within it, from
    ``3 ** 4 = 81`` to ``10 ** 4 = 10,000``) and a translation mass of 0.75 (the full
    distribution gave the occasional weak seed there; 0.75 did not) and three members
    (``n_vocabularies=3``: three vocabulary pairs seeded apart whose paintings are
    averaged, so that no model rests on one seed's k-means partition; about 2.6 times
    one member's fit), each superpixel painted from its 9 nearest words
    (``n_neighbors=9``, the soft assignment: a superpixel near a boundary between words
    is painted from both sides of it, so that where a seed's partition put the
    boundaries matters less; no fit cost, a prediction about 9 times the descent's).
    Between the two sizes the pixels a superpixel covers grow as a power of the frame's
    pixels, from 5.12 at 64x32 to 409.92 at 854x480; every size below 854x480 takes
    three members and the soft assignment.

    Parameters
    ----------
    image_shape : tuple
        ``(H, W)`` or ``(H, W, C)`` of the frames.
    n_train : int
        The number of training pairs.
    random_state : int or None, default=0
    **kwargs
        Further parameters of :class:`~spacp.AppearanceChangePredictor` (``n_jobs``,
        ``memory``, ``verbose``, or ``n_vocabularies=1, n_neighbors=1`` for the paper's
        single model and its descent).

    Returns
    -------
    AppearanceChangePredictor

    Examples
    --------
    >>> from spacp.experiments import default_predictor
    >>> p = default_predictor((480, 854), n_train=900).get_params()
    >>> p["segmenter__n_segments"], p["vocabulary__n_words"], p["dictionary__mass"]
    (1000, 10000, 1.0)
    >>> p["n_vocabularies"], p["n_neighbors"]
    (1, 1)
    >>> p = default_predictor((32, 64), n_train=891).get_params()
    >>> p["segmenter__n_segments"], p["vocabulary__n_words"], p["dictionary__mass"]
    (400, 2401, 0.75)
    >>> p["n_vocabularies"], p["n_neighbors"]
    (3, 9)
    >>> default_predictor((32, 64), 891, n_vocabularies=1, n_neighbors=1).get_params()[
    ...     "n_neighbors"]
    1
    """
    h, w = check_image_shape(image_shape)
    if (not isinstance(n_train, numbers.Integral) or isinstance(n_train, bool)
            or n_train < 1):
        raise ValueError(f"n_train must be a positive number of training pairs, got {n_train!r}")
    pixels = h * w
    if pixels >= _PAPER_PIXELS:
        n_segments, mass, members, neighbors = 1000, 1.0, 1, 1
    else:
        ratio = np.log(pixels / _SMALL_PIXELS) / np.log(_PAPER_PIXELS / _SMALL_PIXELS)
        per_segment = _SMALL_PER_SEGMENT * (_PAPER_PIXELS / 1000 / _SMALL_PER_SEGMENT) ** max(
            0.0, ratio)
        n_segments = int(min(1000, max(8, round(pixels / per_segment))))
        mass, members, neighbors = _SMALL_MASS, _SMALL_MEMBERS, _SMALL_NEIGHBORS
    budget = n_train * n_segments / _DESCRIPTORS_PER_WORD
    branching = max(3, min(10, int(np.floor(budget ** 0.25 + 1e-9))))
    return AppearanceChangePredictor(
        segmenter=SuperpixelSegmenter(n_segments=n_segments),
        descriptor=SuperpixelDescriptor(),
        vocabulary=HierarchicalVocabulary(n_words=branching ** 4, depth=4),
        dictionary=TranslationDictionary(mass=mass),
        random_state=random_state,
        **{"n_vocabularies": members, "n_neighbors": neighbors, **kwargs})


#: the run's own settings, which :func:`prepare_predictor` sets on the predictor
_RUN_PARAMS = ("memory", "n_jobs", "verbose")


def _run_settings(memory, n_jobs, verbose):
    """The run's settings the predictor takes (``memory`` and ``n_jobs`` None: its own)."""
    run = {"verbose": verbose}
    if memory is not None:
        run["memory"] = memory
    if n_jobs is not None:
        run["n_jobs"] = n_jobs
    return run


def _dict_params(params, run):
    """A dict ``predictor``'s parameters, checked by name and by value without any data:
    names the predictor does not have and run settings the run would replace refused,
    estimators given as values cloned (the caller's objects are never changed)."""
    top = AppearanceChangePredictor().get_params(deep=False)
    stages = {k: clone(v) if hasattr(v, "get_params") and not isinstance(v, type) else v
              for k, v in params.items() if isinstance(k, str) and "__" not in k}
    # nested names: those of the stages the dict itself gives (a stage of your own), if any
    valid = AppearanceChangePredictor().set_params(
        **{k: v for k, v in stages.items() if k in top}).get_params()
    unknown = sorted(k if isinstance(k, str) else repr(k) for k in params
                     if not isinstance(k, str) or k not in valid)
    if unknown:
        raise ValueError(f"predictor: {', '.join(unknown)} "
                         f"{'is not a parameter' if len(unknown) == 1 else 'are not parameters'}"
                         " of the default AppearanceChangePredictor (its parameters: "
                         "AppearanceChangePredictor().get_params(), nested ones such as "
                         "'segmenter__n_segments' included)")
    for key in _RUN_PARAMS:
        if key in params and key in run and params[key] != run[key]:
            raise ValueError(
                f"predictor: {key}={params[key]!r} in the dict, but the run sets {key}="
                f"{run[key]!r} on the predictor, which would replace it: give {key} to the "
                f"run (ExperimentRun, the experiment function, run_demo) instead")
    params = {**stages, **{k: v for k, v in params.items() if "__" in k}}
    check_predictor_params(AppearanceChangePredictor().set_params(**params), "predictor")
    return params


def check_predictor_params(predictor, what="predictor"):
    """Every parameter of ``predictor`` and of its stages checked against their
    constraints (a ValueError naming ``what``), before any data is loaded or fitted."""
    from sklearn.utils._param_validation import InvalidParameterError

    try:
        predictor._validate_params()
        predictor._validate_stages()
    except InvalidParameterError as exc:
        raise ValueError(f"{what}: {exc}") from None


def check_predictor(predictor, memory=None, n_jobs=None, verbose=0):
    """``predictor`` as :func:`prepare_predictor` takes it (None, a dict of parameters or
    an AppearanceChangePredictor), checked without any data, so that a run refuses a bad
    one before it loads frames or writes anything (:func:`spacp.demo.run_demo`)."""
    run = _run_settings(memory, n_jobs, verbose)
    if predictor is None:
        return
    if isinstance(predictor, dict):
        _dict_params(predictor, run)
    elif isinstance(predictor, AppearanceChangePredictor):
        check_predictor_params(clone(predictor).set_params(**run))
    else:
        raise TypeError(f"predictor must be an AppearanceChangePredictor or a dict of its "
                        f"parameters, got {type(predictor).__name__}")


def prepare_predictor(predictor, dataset, train_slice, random_state, memory, n_jobs, verbose):
    """A clone of ``predictor`` (or the default one, with the parameters of a dict
    ``predictor`` set on it) with the run's memory, jobs and verbosity, its parameters
    checked (:func:`check_predictor_params`). A dict's ``random_state`` seeds the
    predictor in place of ``random_state``; its ``memory``, ``n_jobs`` or ``verbose`` are
    refused where the run's own would replace them."""
    run = _run_settings(memory, n_jobs, verbose)
    if predictor is None or isinstance(predictor, dict):
        params = {} if predictor is None else _dict_params(predictor, run)
        predictor = default_predictor(dataset.image_shape, train_slice.stop - train_slice.start,
                                      random_state=random_state)
        predictor.set_params(**params)
    elif not isinstance(predictor, AppearanceChangePredictor):
        raise TypeError(f"predictor must be an AppearanceChangePredictor or a dict of its "
                        f"parameters, got {type(predictor).__name__}")
    predictor = clone(predictor).set_params(**run)
    check_predictor_params(predictor)
    return predictor


def row_metrics(c, recall=None):
    """The metrics of a row: max F, recall at 100% precision, the area under the curve,
    and (given the Recall@K of :func:`~spacp.metrics.aligned_evaluation`) R@1 and R@5."""
    out = {"max_f": float(c.max_f_score()), "recall_at_100": float(c.recall_at_precision(1.0)),
           "average_precision": float(c.average_precision())}
    if recall is not None:
        out.update({f"recall_at_{k}": float(v) for k, v in recall.items()})
    return out


def predictor_info(predictor):
    """The predictor's own parameters worth reporting (not the estimators themselves):
    the usual ones, and every other one set away from its default (a dict ``predictor``'s
    ``{"descriptor__color_bins": 4}``: a report names every parameter it was run with)."""
    keep = ("segmenter__n_segments", "segmenter__compactness", "segmenter__backend",
            "vocabulary__n_words", "vocabulary__depth", "dictionary__mass",
            "descriptor__include_y", "random_state",
            "dither",  # rounded or dithered predictions score apart (docs/experiments.md)
            "n_vocabularies",  # and so do one member and the mean of several
            "painting",  # the paper's translation, the aligned or the calibrated painting
            "source_share",  # and the source word's share of every painting
            "still_threshold",  # and a fit on every pair from one without the still ones
            "still_out_of",  # and still pairs out of the fit from out of its k-means
            "n_neighbors")  # and the descent's one word from a soft assignment
    params = predictor.get_params()
    defaults = AppearanceChangePredictor().get_params()
    changed = {k: v for k, v in params.items()
               if k not in keep and k not in _RUN_PARAMS and "__" in k
               and not (hasattr(v, "get_params") and not isinstance(v, type))
               and not k.endswith(tuple(f"__{r}" for r in _RUN_PARAMS))
               and (k not in defaults or not _same(v, defaults[k]))}
    # numpy scalars (dictionary__mass=np.float32(0.5)) as the Python numbers they are: the
    # demo's report writes these as JSON
    return {k: _python_scalar(v) for k, v in
            ({k: params[k] for k in keep if k in params} | changed).items()}


def _python_scalar(value):
    return value.item() if isinstance(value, np.generic) else value


def _same(a, b):
    try:
        return bool(a == b) and type(a) is type(b)
    except (TypeError, ValueError):  # arrays and the like: compare as what they print
        return repr(a) == repr(b)


#: blur strengths of the control, in pixels of a 64-pixel-wide frame (scaled to the frames)
BLUR_SIGMAS = (0.5, 1.0, 1.5)
#: what stands in for the source sequence in a row of :func:`compare_ways`
INPUTS = ("real", "predicted", "word images", "blurred")


def blur_images(images, sigma):
    """Every image Gaussian-blurred with ``sigma`` in pixels of a 64-pixel-wide frame
    (scaled to the images' width), in the images' dtype: the blur control.

    Parameters
    ----------
    images : sequence of images, or one image
        Checked as every image spacp reads is (a masked array is refused).
    sigma : float

    Returns
    -------
    list of ndarray, or one ndarray for one image

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.experiments import blur_images
    >>> spike = np.zeros((32, 64), np.uint8); spike[16, 32] = 255
    >>> out = blur_images([spike], 1.0)[0]
    >>> out.dtype, int(out[16, 32]) < 255, int(out[16, 33]) > 0
    (dtype('uint8'), True, True)
    """
    images, single = check_images(images)
    out = []
    for image in images:
        s = sigma * image.shape[1] / 64.0
        out.append(cv2.GaussianBlur(image, (0, 0), s, borderType=cv2.BORDER_REFLECT))
    return out[0] if single else out


def seqslam_matchers(ds=10, enhance="predicted", n_jobs=None, **params):
    """SeqSLAM for each way of using a prediction: ``{"database": ..., "queries": ...}``.

    ``enhance="predicted"`` normalises along the predicted sequence: OpenSeqSLAM itself
    (along the database) when the database is translated, ``enhance="queries"`` when the
    queries are; ``"database"`` is OpenSeqSLAM both ways; ``"queries"`` and ``"both"`` set
    that axis both ways.

    Parameters
    ----------
    ds : int, default=10
    enhance : {"predicted", "database", "queries", "both"}, default="predicted"
    n_jobs : int, optional
    **params
        Further parameters of :class:`~spacp.place_recognition.SeqSLAM`.

    Returns
    -------
    dict of str to SeqSLAM

    Examples
    --------
    >>> from spacp.experiments import seqslam_matchers
    >>> {way: m.enhance for way, m in seqslam_matchers(10).items()}
    {'database': 'database', 'queries': 'queries'}
    """
    if enhance == "predicted":
        axes = {"database": "database", "queries": "queries"}
    elif enhance in ("database", "queries", "both"):
        axes = {"database": enhance, "queries": enhance}
    else:
        raise ValueError(f"enhance must be 'predicted', 'database', 'queries' or 'both', got "
                         f"{enhance!r}")
    return {way: SeqSLAM(ds=ds, enhance=axis, n_jobs=n_jobs, **params)
            for way, axis in axes.items()}


def _check_frames(**sequences):
    """compare_ways' four sequences: sequences (not one image), all of one length (they
    are aligned: frame i of each shows place i)."""
    for name, images in sequences.items():
        if is_single_image(images):
            raise ValueError(f"{name} is one image; compare_ways takes aligned sequences of "
                             "frames (lists, (n, H, W, 3) arrays or ImageSequences)")
    lengths = {name: len(images) for name, images in sequences.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError("compare_ways takes aligned sequences of one length, got " + ", ".join(
            f"{name} {n}" for name, n in lengths.items()))


def compare_ways(matchers, source, target, predicted, word_images, *, translate="both",
                 blur_sigmas=BLUR_SIGMAS, tolerance=5, names=("source", "target")):
    """Place recognition of aligned test sequences, every way a prediction can be used,
    beside both direct baselines and the two controls.

    ``translate="database"`` puts the source sequence on the database axis (the real one,
    its prediction into the target condition, its word images, or a blur of it) and the
    real target images on the query axis; ``"queries"`` the other way round. Every way also
    gets the direct baseline of the other arrangement (the real target sequence as the
    database), so that a prediction is never compared with the weaker baseline only.

    Parameters
    ----------
    matchers : PlaceMatcher or dict
        One matcher for every way, or ``{"database": m, "queries": m}``
        (:func:`seqslam_matchers`).
    source, target : sequences of images
        The real test frames, aligned.
    predicted, word_images : sequences of images
        The source frames predicted into the target condition, and drawn in their own words.
    translate : {"both", "database", "queries"}
    blur_sigmas : sequence of float
        The blur control's strengths (pixels of a 64-pixel-wide frame); the row reports
        the one that scores best, a conservative control.
    tolerance : int
    names : (str, str)
        The two conditions' names, for the ``database`` column.

    Returns
    -------
    rows : list of dict
        ``translate, database, input, max_f, recall_at_100, average_precision,
        recall_at_1, recall_at_5, sigma, vs_best_direct``
        (``sigma`` the blur of the blurred rows, else None); ``database`` names the condition on the database axis,
        ``input`` what the source sequence is (``real``, ``predicted``, ``word images``,
        ``blurred``).
    curves : list of PRCurve

    Examples
    --------
    >>> from spacp import AppearanceChangePredictor
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import compare_ways, seqslam_matchers, way_summary
    >>> route = make_route(n_frames=40, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> S, W = list(route["summer"]), list(route["winter"])
    >>> acp = AppearanceChangePredictor(random_state=0).set_params(
    ...     segmenter__n_segments=60, vocabulary__n_words=16).fit(S[:20], W[:20])
    >>> rows, curves = compare_ways(seqslam_matchers(4), S[20:], W[20:], acp.predict(S[20:]),
    ...                             acp.word_images(S[20:]), names=("summer", "winter"))
    >>> [(r["translate"], r["database"], r["input"]) for r in rows][:5]
    [('database', 'summer', 'real'), ('database', 'summer', 'predicted'),
     ('database', 'summer', 'word images'), ('database', 'summer', 'blurred'),
     ('database', 'winter', 'real')]
    >>> sorted(way_summary(rows)["database"])
    ['best_direct', 'max_f', 'vs_best_direct', 'vs_blur', 'vs_word_images']
    """
    ways = TRANSLATE_WAYS if check_translate(translate, True) == "both" else (translate,)
    _check_frames(source=source, target=target, predicted=predicted, word_images=word_images)
    if not isinstance(matchers, dict):
        matchers = {way: matchers for way in TRANSLATE_WAYS}
    source, target = list(source), list(target)
    stand_ins = {"real": source, "predicted": list(predicted), "word images": list(word_images)}
    rows, curves = [], []
    directs = {}  # (matcher, source on the database axis): a direct baseline, computed once
    for way in ways:
        matcher = matchers[way]

        def evaluate(images, swapped=False):
            source_is_db = (way == "database") != swapped
            key = (id(matcher), source_is_db)
            if images is source and key in directs:
                return directs[key]
            if source_is_db:
                out = aligned_evaluation(matcher, images, target, tolerance)
            else:
                out = aligned_evaluation(matcher, target, images, tolerance)
            if images is source:
                directs[key] = out
            return out

        for name in INPUTS:
            if name == "blurred":  # the strongest blur of the grid: a conservative control
                tried = [(evaluate(blur_images(source, s)), s) for s in blur_sigmas]
                (c, recall), sigma = max(tried, key=lambda cs: cs[0][0].max_f_score())
                extra = {"sigma": sigma}
            else:
                (c, recall), extra = evaluate(stand_ins[name]), {"sigma": None}
            database = names[0] if way == "database" else names[1]
            rows.append({"translate": way, "database": database, "input": name,
                         **row_metrics(c, recall), **extra})
            curves.append(c)
        c, recall = evaluate(source, swapped=True)  # the other direct baseline, this matcher
        rows.append({"translate": way, "database": names[1] if way == "database" else names[0],
                     "input": "real", **row_metrics(c, recall), "sigma": None})
        curves.append(c)
    best = max(r["max_f"] for r in rows if r["input"] == "real")
    for r in rows:
        r["vs_best_direct"] = r["max_f"] - best
    return rows, curves


def way_summary(rows):
    """For every way in ``rows`` (from :func:`compare_ways`): the prediction's max F, the
    best direct baseline's, the gain over it, and what translation adds over the word images
    and over the blur (each with the same matcher and axes).

    Parameters
    ----------
    rows : list of dict
        The rows of :func:`compare_ways`.

    Returns
    -------
    dict
        ``{way: {"max_f", "best_direct", "vs_best_direct", "vs_word_images", "vs_blur"}}``.

    Examples
    --------
    >>> from spacp.experiments import way_summary
    >>> rows = [{"translate": "database", "input": i, "max_f": f} for i, f in
    ...         (("real", 0.7), ("predicted", 0.9), ("word images", 0.8), ("blurred", 0.75))]
    >>> rows.append({"translate": "database", "input": "real", "max_f": 0.85})
    >>> {k: round(v, 3) for k, v in way_summary(rows)["database"].items()}
    {'max_f': 0.9, 'best_direct': 0.85, 'vs_best_direct': 0.05, 'vs_word_images': 0.1, 'vs_blur': 0.15}
    """
    best = max(r["max_f"] for r in rows if r["input"] == "real")
    out = {}
    for way in TRANSLATE_WAYS:
        mine = {r["input"]: r["max_f"] for r in rows
                if r["translate"] == way and r["input"] != "real"}
        if "predicted" not in mine:
            continue
        p = mine["predicted"]
        out[way] = {"max_f": p, "best_direct": best, "vs_best_direct": p - best,
                    "vs_word_images": p - mine["word images"], "vs_blur": p - mine["blurred"]}
    return out


class ExperimentRun:
    """One split of an aligned dataset under the experiments' protocol, shared by the rows
    of an experiment (and by ``spacp demo``): the conditions and the split checked, the
    predictor prepared, and the fit, the predictions, the word images and the matching
    every way (:func:`compare_ways`), each timed.

    Parameters
    ----------
    dataset : AlignedDataset
    source, target : str or None
        The conditions (``check_dataset``: None picks ``"spring"`` or the first other).
    train : int or float
        Training pairs: the first frames, a count or a fraction.
    gap : int
        Frames left out between training and test.
    predictor : AppearanceChangePredictor, dict or None
        Cloned; None: :func:`default_predictor` for the frames and the training pairs; a
        dict: that default with these parameters set (``{"n_vocabularies": 1}``,
        ``{"segmenter__n_segments": 256}``; names and values checked here, before any
        fit; estimators in it are cloned).
    memory, n_jobs, verbose
        Set on the predictor when given (``memory`` and ``n_jobs`` None: the predictor's);
        a dict ``predictor`` holding one of them with another value is refused (the run's
        would silently replace it).
    random_state : int
        Seeds the default predictor; a dict ``predictor``'s ``random_state`` wins.

    Attributes
    ----------
    source, target : str
    train, test : slice
    predictor : AppearanceChangePredictor
    X_train, y_train, queries, database : ImageSequence
        The training pairs and the test frames (queries: source, database: target).
    seconds : dict
        Time spent in every step so far.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import ExperimentRun, seqslam_matchers
    >>> route = make_route(n_frames=30, image_size=(48, 85), random_state=0)
    >>> run = ExperimentRun(route, None, "winter", 0.5, 0, None, random_state=0)
    >>> _ = run.fit()
    >>> rows, curves = run.ways(seqslam_matchers(4), run.predict(), run.word_images())
    >>> sorted({r["translate"] for r in rows}), run.test
    (['database', 'queries'], slice(15, 30, None))
    """

    def __init__(self, dataset, source, target, train, gap, predictor, memory=None, n_jobs=None,
                 verbose=0, random_state=0):
        self.source, self.target = check_dataset(dataset, source, target)
        self.train, self.test = split(dataset.n_frames, train, gap)
        self.dataset = dataset
        self.memory, self.n_jobs, self.verbose = memory, n_jobs, verbose
        self.predictor = prepare_predictor(predictor, dataset, self.train, random_state, memory,
                                           n_jobs, verbose)
        self.X_train = dataset[self.source][self.train]
        self.y_train = dataset[self.target][self.train]
        self.queries = dataset[self.source][self.test]  # lazy sequences: cheap to hash
        self.database = dataset[self.target][self.test]
        self.seconds = {}
        self._still = {}

    @staticmethod
    def conditions(dataset, source=None, target="winter"):
        """The (source, target) conditions a run of ``dataset`` would use, checked.

        Parameters
        ----------
        dataset : AlignedDataset
        source : str or None
            None: ``"spring"`` if the dataset has it, else its first other condition.
        target : str, default="winter"

        Returns
        -------
        (str, str)

        Examples
        --------
        >>> from spacp.datasets import make_route
        >>> from spacp.experiments import ExperimentRun
        >>> ExperimentRun.conditions(make_route(n_frames=2, image_size=(24, 42)))
        ('spring', 'winter')
        """
        return check_dataset(dataset, source, target)

    def _timed(self, step, function, *args, **kwargs):
        t = time.perf_counter()
        out = function(*args, **kwargs)
        self.seconds[step] = self.seconds.get(step, 0.0) + time.perf_counter() - t
        return out

    def fit(self, predictor=None):
        """Fit ``predictor`` (default: the run's) on the training pairs; returns it."""
        predictor = self.predictor if predictor is None else predictor
        return self._timed("fit", predictor.fit, self.X_train, self.y_train)

    def predict(self, predictor=None):
        """The test queries predicted into the target condition."""
        predictor = self.predictor if predictor is None else predictor
        return self._timed("predict", predictor.predict, self.queries)

    def word_images(self, predictor=None):
        """The test queries drawn in their own words, without translation (a control)."""
        predictor = self.predictor if predictor is None else predictor
        return self._timed("word images", predictor.word_images, self.queries,
                           condition="source")

    def still_test_frames(self, threshold=2.0):
        """Which test frames are still (:func:`spacp.datasets.still_frames` of the source
        and target test frames: a train standing at a station, a dark tunnel), a mask."""
        key = float(threshold)
        if key not in self._still:
            self._still[key] = self._timed(
                "still frames", still_frames,
                AlignedDataset({self.source: self.queries, self.target: self.database}),
                threshold)
        return self._still[key]

    def ways(self, matchers, predicted, words, translate="both", tolerance=5,
             moving_only=False):
        """:func:`compare_ways` on this run's test frames; returns (rows, curves).

        ``moving_only``: the still test frames (:meth:`still_test_frames`) left out of every
        sequence, the predictions' and the word images' too; its rows say so
        (``frames="moving"``).
        """
        queries, database = self.queries, self.database
        if moving_only:
            keep = np.flatnonzero(~self.still_test_frames())
            queries, database = queries[keep], database[keep]
            predicted = [predicted[i] for i in keep]
            words = [words[i] for i in keep]
        rows, curves = self._timed("match", compare_ways, matchers, queries, database,
                                   predicted, words, translate=translate,
                                   tolerance=tolerance, names=(self.source, self.target))
        if moving_only:
            for r in rows:
                r["frames"] = "moving"
        return rows, curves

    def info(self, **more):
        """The run's description for a table's ``info`` (frames, predictor, timings)."""
        return {
            "dataset": self.dataset.name, "source": self.source, "target": self.target,
            "train_frames": [self.train.start, self.train.stop],
            "test_frames": [self.test.start, self.test.stop],
            "predictor": predictor_info(self.predictor),
            "seconds": {k: round(v, 3) for k, v in self.seconds.items()}, **more,
        }
