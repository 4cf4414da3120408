"""The paper's experiments (Fig. 10 to 13) on any aligned dataset.

Every function follows the same protocol: SP-ACP is trained on the first ``train`` frames of
the ``source`` and ``target`` conditions (pixel-aligned pairs); on the remaining frames
(after ``gap`` unused ones), the target condition's real images are the database and the
source condition's images the queries, matched directly ("without prediction") or after
predicting them into the target condition ("with prediction"). Query ``i`` shows the place of
database frame ``i``; a match within ``tolerance`` frames is correct; every query counts in
the recall (reference section 8.1, decision 8).
"""

import time

from sklearn.base import clone
from sklearn.model_selection import ParameterGrid
from .._validation import as_memory

from .._progress import Progress
from ..metrics import PlaceRecognitionScorer, aligned_curve
from ..place_recognition import BriefGist, SeqSLAM
from ._protocol import (
    check_dataset, fit_timed, predictor_info, prepare_predictor, row_metrics, split,
)
from ._table import ResultTable

__all__ = ["brief_gist_variants", "parameter_sweep", "season_pairs", "seqslam_sequence_lengths"]

_MASSES = ["wta", 0.25, 0.5, 0.75, 1.0]
_PAPER_WORDS = [81, 256, 625, 1296, 2401, 4096, 10000]
_PAPER_SEGMENTS = [200, 500, 750, 1000, 1500, 2000, 2500]  # around Table II's 1,000


class _Run:
    """One experiment's data and fitted predictor, shared by its rows."""

    def __init__(self, dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
                 random_state):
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

    def fit(self, predictor=None):
        predictor = self.predictor if predictor is None else predictor
        self.seconds["fit"] = self.seconds.get("fit", 0.0) + fit_timed(
            predictor, self.X_train, self.y_train)
        return predictor

    def predict(self, predictor=None):
        predictor = self.predictor if predictor is None else predictor
        t = time.perf_counter()
        out = predictor.predict(self.queries)
        self.seconds["predict"] = self.seconds.get("predict", 0.0) + time.perf_counter() - t
        return out

    def info(self, **more):
        return {
            "dataset": self.dataset.name, "source": self.source, "target": self.target,
            "train_frames": [self.train.start, self.train.stop],
            "test_frames": [self.test.start, self.test.stop],
            "predictor": predictor_info(self.predictor),
            "seconds": {k: round(v, 3) for k, v in self.seconds.items()}, **more,
        }


def seqslam_sequence_lengths(dataset, *, ds=(2, 4, 6, 10, 20), source=None, target="winter",
                             train=0.25, gap=0, predictor=None, tolerance=5, memory=None,
                             n_jobs=None, verbose=0, random_state=0):
    """SeqSLAM over sequence lengths, with and without prediction (the paper's Fig. 11, 15).

    Parameters
    ----------
    dataset : AlignedDataset
    ds : sequence of int, default=(2, 4, 6, 10, 20)
    source : str, optional
        The query condition; default ``"spring"`` if present, else the first condition that
        is not ``target``.
    target : str, default="winter"
        The database condition (and the one predicted).
    train : int or float, default=0.25
        Training pairs: a count, or a fraction of the frames (the paper: 900 of 3,600).
    gap : int, default=0
        Frames left out between training and test (the paper: 200).
    predictor : AppearanceChangePredictor, optional
        Default :func:`default_predictor` (Table II, scaled to the frame size).
    tolerance : int, default=5
    memory : str, path or joblib.Memory, optional
        Caches segmentations and descriptors (an interrupted run resumes).
    n_jobs : int, optional
    verbose : int, default=0
    random_state : int, default=0

    Returns
    -------
    ResultTable
        Columns ``matcher, ds, prediction, max_f, recall_at_100``.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import default_predictor, seqslam_sequence_lengths
    >>> route = make_route(n_frames=40, image_size=(48, 85), conditions=("spring", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 20).set_params(vocabulary__n_words=16)
    >>> table = seqslam_sequence_lengths(route, ds=(4,), train=20, predictor=acp)
    >>> table.columns
    ('matcher', 'ds', 'prediction', 'max_f', 'recall_at_100')
    >>> len(table)
    2
    """
    run = _Run(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    run.fit()
    predicted = run.predict()
    rows, curves = [], []
    with Progress(2 * len(ds), "SeqSLAM", enabled=verbose > 0) as bar:
        for d in ds:
            for with_prediction, queries in ((False, run.queries), (True, predicted)):
                c = aligned_curve(SeqSLAM(ds=d, n_jobs=n_jobs), run.database, queries, tolerance)
                rows.append({"matcher": "SeqSLAM", "ds": int(d), "prediction": with_prediction,
                             **row_metrics(c)})
                curves.append(c)
                bar.update()
    return ResultTable("seqslam_sequence_lengths", rows, curves, run.info(tolerance=tolerance))


def brief_gist_variants(dataset, *, source=None, target="winter", train=0.25, gap=0,
                        predictor=None, tolerance=5, memory=None, n_jobs=None, verbose=0,
                        random_state=0):
    """BRIEF-Gist variants of the paper's Fig. 10 (a-d).

    - ``direct``: source queries against the target database (no prediction);
    - ``predicted``: predictions with the predictor's translation mass (Table II: all);
    - ``predicted, WTA``: winner-takes-all translations (Fig. 10b);
    - ``predicted vs word images``: predictions against the database's own word images
      (Fig. 10c);
    - ``predicted, without y``: a predictor whose descriptor leaves out the y coordinate
      (Fig. 10d).

    Parameters
    ----------
    dataset : AlignedDataset
    source, target, train, gap, predictor, tolerance, memory, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``matcher, variant, prediction, max_f, recall_at_100``.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import brief_gist_variants, default_predictor
    >>> route = make_route(n_frames=30, image_size=(48, 85), conditions=("spring", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 15).set_params(vocabulary__n_words=16)
    >>> table = brief_gist_variants(route, train=15, predictor=acp)
    >>> table.column("variant")[:2]
    ['direct', 'predicted']
    """
    run = _Run(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    matcher = BriefGist()
    acp = run.fit()
    mass = acp.get_params()["dictionary__mass"]
    predicted = run.predict()
    acp.set_params(dictionary__mass="wta")
    wta = run.predict()
    acp.set_params(dictionary__mass=mass)
    word_images = acp.word_images(run.database, condition="target")
    no_y = run.fit(clone(acp).set_params(descriptor__include_y=False))
    without_y = run.predict(no_y)
    variants = [
        ("direct", False, run.database, run.queries),
        ("predicted", True, run.database, predicted),
        ("predicted, WTA", True, run.database, wta),
        ("predicted vs word images", True, word_images, predicted),
        ("predicted, without y", True, run.database, without_y),
    ]
    rows, curves = [], []
    for name, with_prediction, database, queries in variants:
        c = aligned_curve(matcher, database, queries, tolerance)
        rows.append({"matcher": "BRIEF-Gist", "variant": name, "prediction": with_prediction,
                     **row_metrics(c)})
        curves.append(c)
    return ResultTable("brief_gist_variants", rows, curves, run.info(tolerance=tolerance))


def _sweep_grid(predictor):
    """Fig. 12's three one-parameter sweeps around ``predictor``'s setting; the paper's
    superpixel counts (for 854x480 frames) scaled to the predictor's own count."""
    p = predictor.get_params()
    scale = p["segmenter__n_segments"] / 1000.0
    segments = sorted({max(4, int(round(n * scale))) for n in _PAPER_SEGMENTS})
    return [
        {"vocabulary__n_words": _PAPER_WORDS},
        {"segmenter__n_segments": segments},
        {"dictionary__mass": _MASSES},
    ]


def _fit_and_score(predictor, fit_params, masses, X, y, queries, database, matcher, tolerance,
                   runtime):
    """Fit one setting, then score every translation mass with the place-recognition
    scorer (no refit: the mass is read at prediction time). Module level, so that joblib.Memory can keep its result; ``runtime``
    (memory, n_jobs, verbose) is not part of the cache key."""
    acp = clone(predictor).set_params(**fit_params, **runtime)
    t = time.perf_counter()
    acp.fit(X, y)
    fit_seconds = time.perf_counter() - t
    scorer = PlaceRecognitionScorer(matcher, tolerance=tolerance)
    out = []
    for mass in masses:
        acp.set_params(dictionary__mass=mass)
        c = scorer.curve(acp, queries, database)
        out.append(({**row_metrics(c), "n_words_": int(acp.vocabulary_source_.n_words_),
                     "fit_seconds": round(fit_seconds, 3)}, c))
    return out


def parameter_sweep(dataset, *, param_grid=None, matcher=None, source=None, target="winter",
                    train=0.25, gap=0, predictor=None, tolerance=5, memory=None, n_jobs=None,
                    verbose=0, random_state=0):
    """Place recognition over predictor settings (the paper's Fig. 12).

    Settings that differ only in the translation mass share one fit; every fit's
    segmentations and descriptors go through ``memory``, so settings sharing a superpixel
    count segment every image once (a 7 x 7 x 5 grid segments each image 7 times, not 245),
    and with ``memory`` every finished fit is kept: an interrupted sweep resumes where it
    stopped. A setting that several sub-grids share is run and reported once.

    Parameters
    ----------
    dataset : AlignedDataset
    param_grid : dict or list of dict, optional
        As scikit-learn's ``ParameterGrid``, over the predictor's parameters
        (``vocabulary__n_words``, ``segmenter__n_segments``, ``dictionary__mass``, ...).
        Default: the three one-parameter sweeps of Fig. 12 around the predictor's setting:
        words 81 to 10,000 (``b ** 4``), the paper's superpixel counts 200 to 2,500 scaled
        to the predictor's count (unchanged at 854x480), masses WTA, 0.25, 0.5, 0.75, 1.
    matcher : PlaceMatcher, default=SeqSLAM(ds=10)
    memory : str, path or joblib.Memory, optional
        Strongly advised for grids: the cache of segmentations, descriptors and fits.
    source, target, train, gap, predictor, tolerance, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``n_segments, n_words, mass, n_words_ (words the vocabulary made),
        fit_seconds, max_f, recall_at_100``, one row per setting; ``info["direct"]`` holds
        the metrics without prediction.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import default_predictor, parameter_sweep
    >>> from spacp.place_recognition import SeqSLAM
    >>> route = make_route(n_frames=30, image_size=(48, 85), conditions=("spring", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 15)
    >>> table = parameter_sweep(route, train=15, predictor=acp, matcher=SeqSLAM(ds=4),
    ...     param_grid={"vocabulary__n_words": [16, 81], "dictionary__mass": ["wta", 1.0]})
    >>> len(table), table.column("mass")
    (4, ['wta', 1.0, 'wta', 1.0])
    """
    run = _Run(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    matcher = SeqSLAM(ds=10, n_jobs=n_jobs) if matcher is None else matcher
    grid = _sweep_grid(run.predictor) if param_grid is None else param_grid
    base_params = run.predictor.get_params()
    default_mass = base_params["dictionary__mass"]
    grid_keys = {k for g in ([grid] if isinstance(grid, dict) else grid) for k in g}
    grid_keys.discard("dictionary__mass")
    groups = {}  # full fit parameters -> masses, in the grid's order (duplicates merged)
    for setting in ParameterGrid(grid):
        setting = {k: base_params[k] for k in grid_keys} | dict(setting)
        mass = setting.pop("dictionary__mass", default_mass)
        masses = groups.setdefault(tuple(sorted(setting.items())), [])
        if mass not in masses:
            masses.append(mass)
    job = as_memory(memory).cache(_fit_and_score, ignore=["runtime"])
    runtime_keys = ("memory", "n_jobs", "verbose")
    runtime = {k: run.predictor.get_params()[k] for k in runtime_keys}
    base = clone(run.predictor).set_params(memory=None, n_jobs=None, verbose=0)
    rows, curves = [], []
    t0 = time.perf_counter()
    with Progress(len(groups), "sweep", enabled=verbose > 0) as bar:
        for key, masses in groups.items():
            fit_params = dict(key)
            results = job(base, fit_params, masses, run.X_train, run.y_train, run.queries,
                          run.database, matcher, tolerance, runtime)
            setting = base.get_params()
            setting.update(fit_params)
            for mass, (metrics, c) in zip(masses, results):
                rows.append({"n_segments": int(setting["segmenter__n_segments"]),
                             "n_words": int(setting["vocabulary__n_words"]), "mass": mass,
                             **metrics})
                curves.append(c)
            bar.update()
    run.seconds["sweep"] = time.perf_counter() - t0
    direct = row_metrics(aligned_curve(matcher, run.database, run.queries, tolerance))
    return ResultTable("parameter_sweep", rows, curves,
                       run.info(tolerance=tolerance, matcher=repr(matcher), direct=direct))


def season_pairs(dataset, *, pairs=None, matcher=None, train=0.25, gap=0, predictor=None,
                 tolerance=5, memory=None, n_jobs=None, verbose=0, random_state=0):
    """Prediction between pairs of conditions (the paper's Fig. 13).

    Parameters
    ----------
    dataset : AlignedDataset
    pairs : list of (str, str), optional
        (source, target) pairs; default every ordered pair of the paper's Fig. 13 the
        dataset holds: spring, summer and fall to winter, summer to fall, and their
        reverses; a dataset with other conditions gets every ordered pair.
    matcher : PlaceMatcher, default=SeqSLAM(ds=10)
    train, gap, predictor, tolerance, memory, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``source, target, prediction, max_f, recall_at_100``.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import default_predictor, season_pairs
    >>> from spacp.place_recognition import SeqSLAM
    >>> route = make_route(n_frames=30, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 15).set_params(vocabulary__n_words=16)
    >>> t = season_pairs(route, train=15, predictor=acp, matcher=SeqSLAM(ds=4))
    >>> [(r["source"], r["target"], r["prediction"]) for r in t][:2]
    [('summer', 'winter', False), ('summer', 'winter', True)]
    """
    matcher = SeqSLAM(ds=10, n_jobs=n_jobs) if matcher is None else matcher
    if pairs is None:
        paper = [("spring", "winter"), ("summer", "winter"), ("fall", "winter"),
                 ("summer", "fall"), ("winter", "spring"), ("winter", "summer"),
                 ("winter", "fall"), ("fall", "summer")]
        have = set(dataset.conditions)
        pairs = [p for p in paper if set(p) <= have]
        if not pairs:
            pairs = [(a, b) for a in dataset.conditions for b in dataset.conditions if a != b]
    rows, curves, infos = [], [], []
    for source, target in pairs:
        run = _Run(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
                   random_state)
        run.fit()
        predicted = run.predict()
        for with_prediction, queries in ((False, run.queries), (True, predicted)):
            c = aligned_curve(matcher, run.database, queries, tolerance)
            rows.append({"source": source, "target": target, "prediction": with_prediction,
                         **row_metrics(c)})
            curves.append(c)
        infos.append(run.info())
    return ResultTable("season_pairs", rows, curves,
                       {"tolerance": tolerance, "matcher": repr(matcher), "runs": infos})
