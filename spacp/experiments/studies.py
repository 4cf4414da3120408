"""The paper's experiments (Fig. 10 to 13) on any aligned dataset.

Every function follows the same protocol: SP-ACP is trained on the first ``train`` frames of
the ``source`` and ``target`` conditions (pixel-aligned pairs); on the remaining frames
(after ``gap`` unused ones) the source frames are predicted into the target condition and
matched against the real target frames both ways (:func:`compare_ways`): the predictions as
the database (translated once, offline) with the real target frames as the queries, and the
predictions as the queries against the real target database. Every table holds, beside
them, both direct baselines (either real sequence as the database) and two controls: the
source frames drawn in their own words without translation, and the best Gaussian blur of
the raw source frames. Query ``i`` shows the place of database frame ``i``; a match within
``tolerance`` frames is correct; every query counts in the recall (reference section 8.1,
decision 8).
"""

import time

from sklearn.base import clone
from sklearn.model_selection import ParameterGrid

from .._progress import Progress
from .._validation import as_memory
from ..metrics import aligned_evaluation
from ..place_recognition import BriefGist
from ._protocol import ExperimentRun, compare_ways, row_metrics, seqslam_matchers, way_summary
from ._table import ResultTable

__all__ = ["brief_gist_variants", "parameter_sweep", "season_pairs", "seqslam_sequence_lengths"]

_MASSES = ["wta", 0.25, 0.5, 0.75, 1.0]
_PAPER_WORDS = [81, 256, 625, 1296, 2401, 4096, 10000]
_PAPER_SEGMENTS = [200, 500, 750, 1000, 1500, 2000, 2500]  # around Table II's 1,000


def seqslam_sequence_lengths(dataset, *, ds=(2, 4, 6, 10, 20), source=None, target="winter",
                             train=0.25, gap=0, predictor=None, translate="both",
                             enhance="predicted", tolerance=5, memory=None, n_jobs=None,
                             verbose=0, random_state=0):
    """SeqSLAM over sequence lengths, every way with and without prediction (Fig. 11, 15).

    Parameters
    ----------
    dataset : AlignedDataset
    ds : sequence of int, default=(2, 4, 6, 10, 20)
    source : str, optional
        The condition that is predicted from; default ``"spring"`` if present, else the
        first condition that is not ``target``.
    target : str, default="winter"
        The condition predicted into.
    train : int or float, default=0.25
        Training pairs: a count, or a fraction of the frames (the paper: 900 of 3,600).
    gap : int, default=0
        Frames left out between training and test (the paper: 200).
    predictor : AppearanceChangePredictor or dict, optional
        Default :func:`default_predictor` (scaled to the frame size and the training pairs);
        a dict sets those parameters on it (``{"n_vocabularies": 1}``: the paper's single
        model), as :class:`ExperimentRun` does (its ``random_state`` wins over
        ``random_state``; its ``memory``, ``n_jobs`` or ``verbose`` must agree with the
        function's own).
    translate : {"both", "database", "queries"}, default="both"
        Which ways of using the prediction to report (:func:`compare_ways`); both direct
        baselines and the controls are always reported.
    enhance : {"predicted", "database", "queries", "both"}, default="predicted"
        The axis of SeqSLAM's contrast enhancement (:func:`seqslam_matchers`): along the
        predicted sequence (OpenSeqSLAM itself for a translated database), or as given.
    tolerance : int, default=5
    memory : str, path or joblib.Memory, optional
        Caches segmentations and descriptors (an interrupted run resumes).
    n_jobs : int, optional
    verbose : int, default=0
    random_state : int, default=0

    Returns
    -------
    ResultTable
        Columns ``matcher, ds, translate, database, input, max_f, recall_at_100,
        average_precision, recall_at_1, recall_at_5, sigma, vs_best_direct``;
        ``info["summary"][ds]`` gives, for every way, the gain over
        the better direct baseline and what translation adds over the controls.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import default_predictor, seqslam_sequence_lengths
    >>> route = make_route(n_frames=40, image_size=(48, 85), conditions=("spring", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 20).set_params(vocabulary__n_words=16)
    >>> table = seqslam_sequence_lengths(route, ds=(4,), train=20, predictor=acp)
    >>> table.columns[:6]
    ('matcher', 'ds', 'translate', 'database', 'input', 'max_f')
    >>> sorted({r["input"] for r in table})
    ['blurred', 'predicted', 'real', 'word images']
    >>> sorted(table.info["summary"][4])
    ['database', 'queries']
    """
    run = ExperimentRun(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    run.fit()
    predicted = run.predict()
    words = run.word_images()
    rows, curves, summary = [], [], {}
    with Progress(len(ds), "SeqSLAM", enabled=verbose > 0) as bar:
        for d in ds:
            way_rows, way_curves = run.ways(seqslam_matchers(d, enhance, n_jobs), predicted,
                                            words, translate, tolerance)
            rows += [{"matcher": "SeqSLAM", "ds": int(d), **r} for r in way_rows]
            curves += way_curves
            summary[int(d)] = way_summary(way_rows)
            bar.update()
    return ResultTable("seqslam_sequence_lengths", rows, curves,
                       run.info(tolerance=tolerance, enhance=enhance, summary=summary))


def brief_gist_variants(dataset, *, source=None, target="winter", train=0.25, gap=0,
                        predictor=None, translate="both", tolerance=5, memory=None, n_jobs=None,
                        verbose=0, random_state=0):
    """BRIEF-Gist variants of the paper's Fig. 10 (a-d), every way.

    For every way of using the prediction (``translate``), beside both direct baselines
    and the controls of :func:`compare_ways` (``variant`` ``direct``, ``predicted``, ``word
    images``, ``blurred``):

    - ``predicted, WTA``: winner-takes-all translations (Fig. 10b);
    - ``predicted vs word images``: the predictions against the real target frames drawn in
      their own words (Fig. 10c);
    - ``predicted, without y``: a predictor whose descriptor leaves out the y coordinate
      (Fig. 10d).

    Parameters
    ----------
    dataset : AlignedDataset
    source, target, train, gap, predictor, translate, tolerance, memory, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``matcher, variant, translate, database, input`` and the metrics of
        :func:`compare_ways`.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import brief_gist_variants, default_predictor
    >>> route = make_route(n_frames=30, image_size=(48, 85), conditions=("spring", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 15).set_params(vocabulary__n_words=16)
    >>> table = brief_gist_variants(route, train=15, predictor=acp, translate="queries")
    >>> table.column("variant")
    ['direct', 'predicted', 'word images', 'blurred', 'direct', 'predicted, WTA',
     'predicted vs word images', 'predicted, without y']
    """
    run = ExperimentRun(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    matcher = BriefGist()
    acp = run.fit()
    mass = acp.get_params()["dictionary__mass"]
    predicted = run.predict()
    words = run.word_images()
    acp.set_params(dictionary__mass="wta")
    wta = run.predict()
    acp.set_params(dictionary__mass=mass)
    target_words = acp.word_images(run.database, condition="target")
    no_y = run.fit(clone(acp).set_params(descriptor__include_y=False))
    without_y = run.predict(no_y)
    base, base_curves = run.ways(matcher, predicted, words, translate, tolerance)
    best = max(r["max_f"] for r in base if r["input"] == "real")
    rows, curves = [], []
    ways = [w for w in ("database", "queries") if any(r["translate"] == w for r in base)]
    for way in ways:
        for r, c in zip(base, base_curves):
            if r["translate"] == way:
                variant = "direct" if r["input"] == "real" else r["input"]
                rows.append({"matcher": "BRIEF-Gist", "variant": variant, **r})
                curves.append(c)
        for variant, images, other in (("predicted, WTA", wta, run.database),
                                       ("predicted vs word images", predicted, target_words),
                                       ("predicted, without y", without_y, run.database)):
            db, q = (images, other) if way == "database" else (other, images)
            c, recall = aligned_evaluation(matcher, db, q, tolerance)
            rows.append({"matcher": "BRIEF-Gist", "variant": variant, "translate": way,
                         "database": run.source if way == "database" else run.target,
                         "input": "predicted", **row_metrics(c, recall), "sigma": None,
                         "vs_best_direct": c.max_f_score() - best})
            curves.append(c)
    return ResultTable("brief_gist_variants", rows, curves,
                       run.info(tolerance=tolerance, summary=way_summary(base)))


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


def _fit_and_score(predictor, fit_params, masses, X, y, queries, database, matchers, translate,
                   tolerance, names, runtime):
    """Fit one setting, then match every translation mass every way, with the controls (no
    refit: the mass is read at prediction time). Module level, so that joblib.Memory can
    keep its result; ``runtime`` (memory, n_jobs, verbose) is not part of the cache key."""
    acp = clone(predictor).set_params(**fit_params, **runtime)
    t = time.perf_counter()
    acp.fit(X, y)
    fit_seconds = time.perf_counter() - t
    words = acp.word_images(queries, condition="source")
    out = []
    for mass in masses:
        acp.set_params(dictionary__mass=mass)
        rows, curves = compare_ways(matchers, queries, database, acp.predict(queries), words,
                                    translate=translate, tolerance=tolerance, names=names)
        summary = way_summary(rows)
        for way, s in summary.items():
            k = next(i for i, r in enumerate(rows)
                     if r["translate"] == way and r["input"] == "predicted")
            out.append(({"translate": way, "n_words_": int(acp.vocabulary_source_.n_words_),
                         "fit_seconds": round(fit_seconds, 3), "max_f": s["max_f"],
                         "recall_at_100": rows[k]["recall_at_100"],
                         "average_precision": rows[k]["average_precision"],
                         "recall_at_1": rows[k]["recall_at_1"],
                         "recall_at_5": rows[k]["recall_at_5"],
                         "vs_best_direct": s["vs_best_direct"],
                         "vs_word_images": s["vs_word_images"], "vs_blur": s["vs_blur"]},
                        curves[k], mass))
    directs = [r for r in rows if r["input"] == "real"]
    return out, directs


# the predictor's parameters a sweep's rows always show (and the mass, a column too)
_SWEEP_COLUMNS = {"segmenter__n_segments", "vocabulary__n_words"}


def _words(value):
    """A setting's words as a row shows them: the number, or ``"auto"`` (the words made are
    the row's ``n_words_``)."""
    return value if isinstance(value, str) else int(value)


def _cell(value):
    """A grid value as a table cell: plain values as they are, anything else by repr."""
    return value if value is None or isinstance(value, (bool, int, float, str)) else repr(value)


def parameter_sweep(dataset, *, param_grid=None, matcher=None, source=None, target="winter",
                    train=0.25, gap=0, predictor=None, translate="both", enhance="predicted",
                    tolerance=5, memory=None, n_jobs=None, verbose=0, random_state=0):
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
        A predictor of ``painting="aligned"`` uses no mass: its rows of several masses
        repeat one prediction.
    matcher : PlaceMatcher, optional
        Default SeqSLAM(ds=10) enhanced as ``enhance`` says (:func:`seqslam_matchers`); a
        matcher given here is used both ways.
    memory : str, path or joblib.Memory, optional
        Strongly advised for grids: the cache of segmentations, descriptors and fits.
    source, target, train, gap, predictor, translate, enhance, tolerance, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``n_segments, n_words, mass``, then every other parameter the grid
        sets under its own name (``dither``, ``segmenter__compactness``, ...), then
        ``translate, n_words_ (words the source vocabulary made; under
        n_words="auto" the target's may differ), fit_seconds, max_f,
        recall_at_100, average_precision, recall_at_1, recall_at_5, vs_best_direct,
        vs_word_images, vs_blur``,
        one row per setting and way (:func:`way_summary`); ``info["direct"]`` holds the
        direct baselines.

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
    >>> len(table), table.column("mass")[:4], table.column("translate")[:2]
    (8, ['wta', 'wta', 1.0, 1.0], ['database', 'queries'])
    """
    run = ExperimentRun(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
               random_state)
    matchers = seqslam_matchers(10, enhance, n_jobs) if matcher is None else matcher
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
    rows, curves, directs = [], [], []
    t0 = time.perf_counter()
    with Progress(len(groups), "sweep", enabled=verbose > 0) as bar:
        for key, masses in groups.items():
            fit_params = dict(key)
            results, directs = job(base, fit_params, masses, run.X_train, run.y_train,
                                   run.queries, run.database, matchers, translate, tolerance,
                                   (run.source, run.target), runtime)
            setting = base.get_params()
            setting.update(fit_params)
            # the grid's other parameters as columns of their own: rows of a grid over
            # dither (or compactness, ...) were otherwise indistinguishable
            others = {k: _cell(setting[k]) for k in sorted(grid_keys - _SWEEP_COLUMNS)}
            for metrics, c, mass in results:
                rows.append({"n_segments": int(setting["segmenter__n_segments"]),
                             "n_words": _words(setting["vocabulary__n_words"]), "mass": mass,
                             **others, **metrics})
                curves.append(c)
            bar.update()
    run.seconds["sweep"] = time.perf_counter() - t0
    return ResultTable("parameter_sweep", rows, curves,
                       run.info(tolerance=tolerance, matcher=repr(matchers), enhance=enhance,
                                direct=directs))


def season_pairs(dataset, *, pairs=None, matcher=None, train=0.25, gap=0, predictor=None,
                 translate="both", enhance="predicted", tolerance=5, memory=None, n_jobs=None,
                 verbose=0, random_state=0):
    """Prediction between pairs of conditions (the paper's Fig. 13).

    Parameters
    ----------
    dataset : AlignedDataset
    pairs : list of (str, str), optional
        (source, target) pairs; default every ordered pair of the paper's Fig. 13 the
        dataset holds: spring, summer and fall to winter, summer to fall, and their
        reverses; a dataset with other conditions gets every ordered pair.
    matcher : PlaceMatcher, optional
        As in :func:`parameter_sweep`.
    train, gap, predictor, translate, enhance, tolerance, memory, n_jobs, verbose, random_state
        As in :func:`seqslam_sequence_lengths`.

    Returns
    -------
    ResultTable
        Columns ``source, target`` and those of :func:`compare_ways`; ``info["summary"]``
        gives every pair's gains.

    Examples
    --------
    >>> from spacp.datasets import make_route
    >>> from spacp.experiments import default_predictor, season_pairs
    >>> from spacp.place_recognition import SeqSLAM
    >>> route = make_route(n_frames=30, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> acp = default_predictor(route.image_shape, 15).set_params(vocabulary__n_words=16)
    >>> t = season_pairs(route, train=15, predictor=acp, matcher=SeqSLAM(ds=4))
    >>> [(r["source"], r["target"], r["translate"], r["input"]) for r in t][:2]
    [('summer', 'winter', 'database', 'real'), ('summer', 'winter', 'database', 'predicted')]
    """
    matchers = seqslam_matchers(10, enhance, n_jobs) if matcher is None else matcher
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
        run = ExperimentRun(dataset, source, target, train, gap, predictor, memory, n_jobs, verbose,
                   random_state)
        run.fit()
        way_rows, way_curves = run.ways(matchers, run.predict(), run.word_images(), translate,
                                        tolerance)
        rows += [{"source": source, "target": target, **r} for r in way_rows]
        curves += way_curves
        infos.append(run.info(summary=way_summary(way_rows)))
    return ResultTable("season_pairs", rows, curves,
                       {"tolerance": tolerance, "matcher": repr(matchers), "enhance": enhance,
                        "runs": infos})
