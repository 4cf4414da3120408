"""The main job: train SP-ACP, predict, match every way with and without prediction, report.

:func:`run_demo` is what ``spacp demo`` runs. On the built-in route (no data needed) or on a
folder of aligned frames, it trains the predictor on the first part of the route (spring or
summer to winter), predicts the rest, and evaluates BRIEF-Gist and SeqSLAM (ds = 4, 10, 20)
both ways (the predictions as the database against the real target frames, and as the
queries against the real target database; :func:`spacp.experiments.compare_ways`), beside
both direct baselines and the controls (the word images without translation, the best blur),
and writes a report folder:

- ``precision_recall.png``: the curves (solid with prediction, dashed: the better direct);
- ``fig9_predictions.png``: queries, their word images, predictions and the real target;
- ``fig8_word_pairs.png``: frequent source words beside their most probable target words;
- ``results.json``: every number, the parameters, the versions and the timings;
- ``report.html``: all of it on one page.
"""

import html
import json
import platform
import time
from pathlib import Path

import cv2
import joblib
import numba
import numpy as np
import scipy
import sklearn

from ._imaging import image_grid
from ._io import atomic_path, check_folder_path, write_bytes_atomic, write_image
from ._progress import Progress
from ._sequence import AlignedDataset, ImageSequence
from ._version import __version__
from .datasets import load_aligned, make_route
from .experiments import ExperimentRun, check_predictor, seqslam_matchers, way_summary
from .metrics import check_translate
from .place_recognition import BriefGist, SeqSLAM
from .plotting import plot_precision_recall, prediction_montage

__all__ = ["run_demo"]

_DS = (4, 10, 20)


def _versions():
    import skimage  # light: scikit-image is loaded only for its version number

    return {"spacp": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "scikit-image": skimage.__version__,
            "opencv": cv2.__version__, "scikit-learn": sklearn.__version__,
            "joblib": joblib.__version__, "numba": numba.__version__,
            "platform": platform.platform()}


def _materialise(dataset, conditions, quiet):
    """Every frame of the conditions decoded (or rendered) once, in memory; frame-major, so
    that the built-in route renders each place's geometry once for all conditions."""
    seqs = [dataset[c] for c in conditions]
    shape = tuple(seqs[0].image_shape)
    frames = [np.empty((len(s),) + shape, np.uint8) for s in seqs]
    with Progress(dataset.n_frames, "load frames", enabled=not quiet) as bar:
        for i in range(dataset.n_frames):
            for seq, arr in zip(seqs, frames):
                arr[i] = seq[i]
            bar.update()
    return AlignedDataset({c: ImageSequence.from_array(a, s.names)
                           for c, s, a in zip(conditions, seqs, frames)},
                          dataset.places, dataset.name)


def _word_pairs_sheet(acp, n_rows=10, n_targets=4, cell=56):
    """Fig. 8: source words beside their most probable target words (the probability
    written under each). The words are spread over the vocabulary (evenly spaced ids among
    the more frequent half; ids are depth-first, so neighbours are alike), not the most
    frequent ones, which on a landscape are all sky."""
    T = acp.dictionary_.translation_matrix(1.0).tocsr()
    counts = np.asarray(acp.dictionary_.counts_.sum(axis=1)).ravel()
    seen = np.flatnonzero(counts)
    frequent = seen[counts[seen] >= np.median(counts[seen])]
    words = frequent[np.unique(np.linspace(0, len(frequent) - 1, n_rows).astype(int))]
    src = acp.vocabulary_source_.word_patches_
    dst = acp.vocabulary_target_.word_patches_

    def tile(patch, text=None):
        im = (np.clip(patch, 0, 1) * 255 + 0.5).astype(np.uint8)
        im = cv2.resize(im, (cell, cell), interpolation=cv2.INTER_NEAREST)
        if text is None:
            return im
        band = np.full((14, cell, 3), 255, np.uint8)
        cv2.putText(band, text, (2, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1,
                    cv2.LINE_AA)
        return np.vstack([im, band])

    rows = []
    for w in words:
        row = T.getrow(int(w))
        order = np.argsort(-row.data, kind="stable")[:n_targets]
        cells = [tile(src[w], f"word {w}")]
        cells += [tile(dst[row.indices[k]], f"p={row.data[k]:.2f}") for k in order]
        rows.append(cells)
    labels = ["source word"] + [f"target {k + 1}" for k in range(n_targets)]
    return image_grid(rows, col_labels=labels)


def _plot_curves(curves, path):
    try:
        import matplotlib  # optional: spacp[plot]

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # optional: spacp[plot]
    except ImportError:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    plot_precision_recall([c for c in curves if c["matcher"] == "SeqSLAM"], ax=axes[0],
                          title="SeqSLAM")
    plot_precision_recall([c for c in curves if c["matcher"] == "BRIEF-Gist"], ax=axes[1],
                          title="BRIEF-Gist")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return True


def _way_table(rows, translate):
    """(header, body) of the ways table: every matcher's better direct baseline, both ways
    (with their gains), the controls and the verdict for the chosen way."""
    header = ["matcher", "ds", "best direct", "translated database", "translated queries",
              "word images (no translation)", "blur",
              f"prediction helps (translated {translate})"]
    body = []
    for r in rows:
        w = r["ways"]
        chosen = w[translate]
        helps = "yes" if chosen["vs_best_direct"] > 0 else "no"
        controls = max(chosen["max_f"] - chosen["vs_word_images"],
                       chosen["max_f"] - chosen["vs_blur"])
        if helps == "yes" and chosen["max_f"] <= controls:
            helps = "no (a control does as well)"
        body.append([
            r["matcher"], str(r["ds"] or "-"), f"{chosen['best_direct']:.3f}",
            f"{w['database']['max_f']:.3f} ({w['database']['vs_best_direct']:+.3f})",
            f"{w['queries']['max_f']:.3f} ({w['queries']['vs_best_direct']:+.3f})",
            f"{chosen['max_f'] - chosen['vs_word_images']:.3f}",
            f"{chosen['max_f'] - chosen['vs_blur']:.3f}", helps])
    return header, body


def _metric_table(rows, translate):
    """(header, body): the chosen way's prediction beside the better direct baseline in
    every metric."""
    keys = ("max_f", "recall_at_100", "average_precision", "recall_at_1", "recall_at_5")
    header = ["matcher", "ds", "", "max F", "R@100%P", "AUC", "R@1", "R@5"]
    body = []
    for r in rows:
        best = max((x for x in r["rows"] if x["input"] == "real"), key=lambda x: x["max_f"])
        mine = next(x for x in r["rows"] if x["translate"] == translate
                    and x["input"] == "predicted")
        for label, x in (("better direct", best), (f"translated {translate}", mine)):
            body.append([r["matcher"], str(r["ds"] or "-"), label]
                        + [f"{x[k]:.3f}" for k in keys])
    return header, body


def _markdown(table):
    header, body = table
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in body])


def _html_table(table):
    header, body = table
    out = ["<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in header) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
            for row in body]
    return "\n".join(out + ["</table>"])


def _advice(rows, translate):
    """Plain words: which way helped, and a warning when the chosen way did not."""
    other = "queries" if translate == "database" else "database"
    n = len(rows)
    won = {w: sum(r["ways"][w]["vs_best_direct"] > 0 for r in rows) for w in (translate, other)}
    text = (f"Translated {translate} beat the better direct baseline for {won[translate]} of "
            f"{n} matchers (translated {other}: {won[other]} of {n}).")
    warnings = []
    for r in rows:
        mine, theirs = r["ways"][translate], r["ways"][other]
        label = r["matcher"] + (f" ds={r['ds']}" if r["ds"] else "")
        if mine["vs_best_direct"] < 0:
            hint = (f"; translated {other} scored {theirs['max_f']:.3f}"
                    if theirs["max_f"] > mine["max_f"] else "")
            warnings.append(f"warning: {label}: translated {translate} ({mine['max_f']:.3f}) "
                            f"scored below direct matching ({mine['best_direct']:.3f}){hint}")
    return text, warnings


def _html(results, tables, images):
    figs = "\n".join(f'<h2>{html.escape(title)}</h2><img src="{name}" alt="{html.escape(title)}">'
                     for name, title in images)
    params = html.escape(json.dumps(results["parameters"], indent=2))
    info = html.escape(json.dumps({k: results[k] for k in ("data", "timings_seconds", "versions")},
                                  indent=2))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>spacp demo report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:4px 8px;text-align:right}}
img{{max-width:100%;border:1px solid #ddd}}pre{{background:#f6f6f6;padding:1em}}</style></head>
<body><h1>spacp demo: appearance change prediction for place recognition</h1>
<p>{html.escape(results['summary'])}</p>
{"".join(f"<p><strong>{html.escape(w)}</strong></p>" for w in results["warnings"])}
{"".join(_html_table(t) for t in tables)}
{figs}
<h2>Parameters</h2><pre>{params}</pre>
<h2>Data, timings and versions</h2><pre>{info}</pre>
</body></html>
"""


def run_demo(data=None, out="spacp-demo", *, source=None, target="winter", train=0.5, gap=0,
             n_frames=600, image_size=(120, 214), translate="database", tolerance=5,
             predictor=None, n_jobs=None, quiet=False, random_state=0):
    """Train SP-ACP, predict, evaluate BRIEF-Gist and SeqSLAM every way with and without the
    prediction, and write the report folder.

    Parameters
    ----------
    data : str, path or AlignedDataset, optional
        A folder with one sub-folder of aligned frames per condition (such as
        ``nordland_64x32`` with ``summer/`` and ``winter/``), or a dataset. Default: the
        built-in route (spring and winter).
    out : str or path, default="spacp-demo"
        The report folder (created; files in it are replaced atomically).
    source : str, optional
        The query condition; default ``"spring"`` if the data has it, else the first
        condition that is not ``target``.
    target : str, default="winter"
    train : int or float, default=0.5
        Training pairs: the first frames, a count or a fraction.
    gap : int, default=0
        Frames left out between training and test.
    n_frames, image_size : int, (int, int)
        The built-in route's length and frame size (ignored with ``data``).
    translate : {"database", "queries"}, default="database"
        The way the report recommends and judges ("prediction helps"); both are measured
        and printed. ``"database"``: the source frames predicted into the target condition
        are the database, the real target frames the queries (the way that helps on the
        real Nordland frames, docs/experiments.md); ``"queries"``: the other way round.
        SeqSLAM enhances contrast along the predicted sequence either way.
    tolerance : int, default=5
    predictor : AppearanceChangePredictor or dict, optional
        The predictor to train (cloned). Default:
        :func:`spacp.experiments.default_predictor` for the frames and the training pairs;
        a dict sets those parameters on it (``{"n_vocabularies": 1}``: the paper's single
        model; ``spacp demo --vocabularies 1``). Checked, names and values, before the
        report folder is made or a frame loaded. A dict's ``random_state`` seeds the
        predictor alone (``random_state`` still seeds the route); ``n_jobs`` and
        ``verbose`` are the demo's own (``n_jobs``, ``quiet``): a dict's that differ are
        refused. ``results.json`` records the predictor's parameters, those the dict set
        included.
    n_jobs : int, optional
        Parallel image work (joblib) and SeqSLAM threads.
    quiet : bool, default=False
        No progress bars.
    random_state : int, default=0
        Seeds the route and the vocabularies.

    Returns
    -------
    dict
        The content of ``results.json``: ``summary``, ``warnings``, ``table`` and
        ``metrics_table`` (Markdown: the ways, and the recommended way's max F, R@100%P,
        AUC, R@1 and R@5 beside the better direct baseline's) to print, ``results`` (per
        matcher: ``ways``, the summary of every way as
        :func:`spacp.experiments.way_summary` gives it, and ``rows``, every row of
        :func:`spacp.experiments.compare_ways` with its curve), ``moving_frames`` (SeqSLAM
        ds=10 every way on the test frames that are not still,
        :func:`spacp.datasets.still_frames`, with ``n_still`` and ``n_moving``; None when
        no test frame is still), ``data``, ``parameters``, ``timings_seconds``,
        ``versions``.

    Examples
    --------
    >>> import tempfile
    >>> from spacp.demo import run_demo
    >>> res = run_demo(out=tempfile.mkdtemp(), n_frames=40, image_size=(48, 85), quiet=True)
    >>> [r["matcher"] for r in res["results"]]
    ['BRIEF-Gist', 'SeqSLAM', 'SeqSLAM', 'SeqSLAM']
    """
    check_translate(translate)
    # a bad predictor (a name it lacks, mass=2) is refused before any folder or frame
    check_predictor(predictor, n_jobs=n_jobs, verbose=0 if quiet else 1)
    t_start = time.perf_counter()
    out = Path(out)
    check_folder_path(out, "out")  # a file in the way is named before the frames load
    t = time.perf_counter()
    dataset, data_label, (source, target) = _load(data, n_frames, image_size, source, target,
                                                  random_state, quiet)
    load_seconds = time.perf_counter() - t
    out.mkdir(parents=True, exist_ok=True)  # only once there is something to write there
    run = ExperimentRun(dataset, source, target, train, gap, predictor, n_jobs=n_jobs,
                        verbose=0 if quiet else 1, random_state=random_state)
    acp = run.fit()
    predicted, words = run.predict(), run.word_images()
    rows, curves = _match_every_way(run, predicted, words, tolerance, n_jobs, quiet)
    moving = _match_moving(run, predicted, words, tolerance, n_jobs)
    t = time.perf_counter()
    images = _figures(out, acp, run, curves)
    timings = {"load": load_seconds, **run.seconds, "report": time.perf_counter() - t,
               "total": time.perf_counter() - t_start}
    results = _results(run, rows, moving, data_label, translate, tolerance, n_jobs,
                       random_state, timings)
    write_bytes_atomic(out / "results.json", json.dumps(results, indent=1, default=str).encode())
    tables = (_way_table(_with_moving(rows, moving), translate), _metric_table(rows, translate))
    write_bytes_atomic(out / "report.html", _html(results, tables, images).encode())
    return results


def _load(data, n_frames, image_size, source, target, random_state, quiet):
    """The dataset (the two conditions in memory), a label for it, and (source, target)."""
    if data is None:
        dataset = make_route(n_frames=n_frames, image_size=tuple(image_size),
                             conditions=("spring", "winter"), random_state=random_state,
                             lazy=True)
        label = f"built-in route, {n_frames} frames of {image_size[0]}x{image_size[1]}"
    elif isinstance(data, AlignedDataset):
        dataset, label = data, data.name or "dataset"
    else:
        dataset, label = load_aligned(data, check="first"), str(data)
    conditions = ExperimentRun.conditions(dataset, source, target)
    return _materialise(dataset, conditions, quiet), label, conditions


def _match_every_way(run, predicted, words, tolerance, n_jobs, quiet):
    """Every matcher every way (:func:`compare_ways`): the rows of the report, and the
    curves to plot (the better direct baseline and both ways of every matcher)."""
    matchers = [("BRIEF-Gist", None, BriefGist())] + [
        ("SeqSLAM", ds, seqslam_matchers(ds, "predicted", n_jobs)) for ds in _DS]
    rows, curves = [], []
    with Progress(len(matchers), "match", enabled=not quiet) as bar:
        for name, ds, matcher in matchers:
            way_rows, way_curves = run.ways(matcher, predicted, words, tolerance=tolerance)
            for r, c in zip(way_rows, way_curves):
                r["curve"] = {"recall": c.recall.tolist(), "precision": c.precision.tolist()}
            rows.append({"matcher": name, "ds": ds, "ways": way_summary(way_rows),
                         "rows": way_rows})
            curves += _curves_to_plot(name, ds, way_rows, way_curves)
            bar.update()
    return rows, curves


def _match_moving(run, predicted, words, tolerance, n_jobs):
    """SeqSLAM ds=10 every way on the moving test frames alone (the still ones left out:
    :func:`spacp.datasets.still_frames`), or None when no test frame is still."""
    still = run.still_test_frames()
    if not still.any():
        return None
    way_rows, _ = run.ways(seqslam_matchers(10, "predicted", n_jobs), predicted, words,
                           tolerance=tolerance, moving_only=True)
    return {"matcher": "SeqSLAM", "ds": 10, "n_still": int(still.sum()),
            "n_moving": int((~still).sum()), "ways": way_summary(way_rows), "rows": way_rows}


def _with_moving(rows, moving):
    """The rows of the ways table: every matcher, then SeqSLAM on the moving frames."""
    if moving is None:
        return rows
    return rows + [dict(moving, matcher="SeqSLAM, moving frames only")]


def _moving_text(moving, translate):
    if moving is None:
        return ""
    w = moving["ways"][translate]
    return (f" On the {moving['n_moving']} moving test frames alone ({moving['n_still']} "
            f"still ones left out: the train standing at a station or in a dark tunnel, "
            f"where no matcher can tell neighbouring frames apart), SeqSLAM ds=10: better "
            f"direct {w['best_direct']:.3f}, translated {translate} {w['max_f']:.3f} "
            f"({w['vs_best_direct']:+.3f}).")


def _curves_to_plot(name, ds, way_rows, way_curves):
    tag = f"ds={ds} " if ds else ""
    best = max((c for r, c in zip(way_rows, way_curves) if r["input"] == "real"),
               key=lambda c: c.max_f_score())
    out = [{"curve": best, "ds": ds, "predicted": False, "matcher": name,
            "label": f"{tag}best direct"}]
    for way in ("database", "queries"):
        k = next(i for i, r in enumerate(way_rows)
                 if r["translate"] == way and r["input"] == "predicted")
        out.append({"curve": way_curves[k], "ds": ds, "predicted": True,
                    "linestyle": "-" if way == "database" else ":", "matcher": name,
                    "label": f"{tag}translated {way}"})
    return out


def _figures(out, acp, run, curves):
    """The report's figures written into ``out``: [(file name, title)]."""
    images = []
    if _plot_curves(curves, out / "precision_recall.png"):
        images.append(("precision_recall.png", "Precision-recall (solid: translated "
                       "database, dotted: translated queries, dashed: the better direct "
                       "baseline)"))
    write_image(out / "fig9_predictions.png",
                prediction_montage(acp, list(run.queries), list(run.database)))
    images.append(("fig9_predictions.png", "Predictions (as the paper's Fig. 9)"))
    write_image(out / "fig8_word_pairs.png", _word_pairs_sheet(acp))
    images.append(("fig8_word_pairs.png", "Word pairs (as the paper's Fig. 8): frequent "
                   "source words and their most probable target words"))
    return images


def _results(run, rows, moving, data_label, translate, tolerance, n_jobs, random_state,
             timings):
    """The content of results.json."""
    acp, source, target = run.predictor, run.source, run.target
    train, test = run.train, run.test
    advice, warnings = _advice(rows, translate)
    summary = (f"{data_label}: trained {source} -> {target} on frames "
               f"{train.start}-{train.stop - 1}, tested on frames {test.start}-{test.stop - 1} "
               f"({len(run.queries)} {source} and {len(run.database)} {target} images, "
               f"tolerance {tolerance} frames), {source} predicted into {target}, every way. "
               f"{advice}{_moving_text(moving, translate)}")
    seqslam = {k: v for k, v in SeqSLAM().get_params().items()
               if k not in ("n_jobs", "chunk_size", "ds")}
    return {
        "summary": summary,
        "warnings": warnings,
        "translate": translate,
        "table": _markdown(_way_table(_with_moving(rows, moving), translate)),
        "metrics_table": _markdown(_metric_table(rows, translate)),
        "data": {"source": data_label, "conditions": [source, target],
                 "image_shape": list(run.dataset.image_shape),
                 "train_frames": [train.start, train.stop],
                 "test_frames": [test.start, test.stop], "tolerance": tolerance},
        "parameters": {"predictor": run.info()["predictor"],
                       "words_made": {"source": int(acp.vocabulary_source_.n_words_),
                                      "target": int(acp.vocabulary_target_.n_words_)},
                       "brief_gist": BriefGist().get_params(),
                       "seqslam": seqslam | {"ds": list(_DS)},
                       "n_jobs": n_jobs, "random_state": random_state},
        "results": rows,
        "moving_frames": moving,
        "timings_seconds": {k: round(v, 3) for k, v in timings.items()},
        "versions": _versions(),
    }
