"""The tidy result of an experiment: one row per measurement, with its curve kept aside."""

import html
import io
import json
from dataclasses import dataclass, field

import numpy as np

from .._display import png_html
from ..plotting import plot_precision_recall


def _plain(value):
    """A JSON-friendly copy of a row value: numpy scalars and arrays become Python numbers
    and lists, NaN and infinities ``None`` (JSON has neither)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if np.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


@dataclass(frozen=True)
class ResultTable:
    """Rows of an experiment: the same columns in every row, plus each row's PR curve.

    Parameters
    ----------
    name : str
        The experiment (``"seqslam_sequence_lengths"``, ...).
    rows : list of dict
        One measurement per row: the setting (matcher, ds, prediction, parameters, ...) and
        the metrics ``max_f`` and ``recall_at_100`` (recall at 100% precision).
    curves : list of PRCurve
        ``curves[i]`` is the precision-recall curve of ``rows[i]``.
    info : dict
        The protocol: conditions, split, predictor parameters, timings.

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.experiments import ResultTable
    >>> from spacp.metrics import PRCurve
    >>> c = PRCurve(np.array([1.0, 0.5]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    >>> t = ResultTable("demo", [{"ds": 4, "prediction": False, "max_f": 0.5}], [c])
    >>> t.columns, t.column("max_f")
    (('ds', 'prediction', 'max_f'), [0.5])
    >>> print(t.to_markdown())
    | ds | prediction | max_f |
    |---|---|---|
    | 4 | no | 0.500 |
    """

    name: str
    rows: list
    curves: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        rows = [dict(r) for r in self.rows]
        keys = [tuple(r) for r in rows]
        if len(set(keys)) > 1:
            raise ValueError(f"rows of {self.name!r} differ in their columns: {sorted(set(keys))}")
        if self.curves and len(self.curves) != len(rows):
            raise ValueError(f"{len(self.curves)} curves for {len(rows)} rows")
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "curves", list(self.curves))

    def __len__(self):
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    @property
    def columns(self):
        """The column names, in order."""
        return tuple(self.rows[0]) if self.rows else ()

    def column(self, name):
        """The values of one column, row by row."""
        if name not in self.columns:
            raise KeyError(f"no column {name!r}; the columns are {list(self.columns)}")
        return [r[name] for r in self.rows]

    def to_dict(self):
        """Everything but the curves' arrays, as JSON-ready Python objects; the curves
        become their (recall, precision) points."""
        return {
            "name": self.name,
            "rows": [_plain(r) for r in self.rows],
            "curves": [{"recall": _plain(c.recall), "precision": _plain(c.precision)}
                       for c in self.curves],
            "info": _plain(self.info),
        }

    def to_json(self, **kwargs):
        """:meth:`to_dict` as a JSON string: valid JSON (NaN and infinities become
        ``null``; anything else JSON does not know becomes its ``str``)."""
        kwargs.setdefault("allow_nan", False)
        kwargs.setdefault("default", str)
        return json.dumps(self.to_dict(), **kwargs)

    def to_pandas(self):
        """The rows as a pandas DataFrame (pandas is not a dependency of spacp)."""
        try:
            import pandas as pd  # optional: not a dependency of spacp
        except ImportError:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame(self.rows)

    def to_markdown(self):
        """The rows as a Markdown table (floats with three decimals, booleans yes/no)."""
        lines = ["| " + " | ".join(map(str, self.columns)) + " |",
                 "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(_cell(r[c]) for c in self.columns) + " |" for r in self.rows]
        return "\n".join(lines)

    def _repr_html_(self):
        """The table (as :meth:`to_markdown` formats it) and, when matplotlib is installed,
        its precision-recall curves as an inline picture: what a notebook shows."""
        def cell(v):
            return html.escape(_cell(v))

        head = "".join(f"<th>{html.escape(str(c))}</th>" for c in self.columns)
        body = "".join("<tr>" + "".join(f"<td>{cell(r[c])}</td>" for c in self.columns)
                       + "</tr>" for r in self.rows)
        out = (f"<div><b>{html.escape(str(self.name))}</b>: {len(self)} rows"
               f"<table><tr>{head}</tr>{body}</table>")
        if self.curves:
            try:
                import matplotlib  # optional: spacp[plot]
            except ImportError:
                return out + "</div>"
            with matplotlib.rc_context({"backend": "Agg"}):
                import matplotlib.pyplot as plt  # optional: spacp[plot]

                try:
                    ax = self.plot()
                except Exception as exc:  # a picture never raises: odd curves, odd rows
                    plt.close("all")
                    return out + f"<p>(no plot: {html.escape(str(exc))})</p></div>"
                buf = io.BytesIO()
                ax.figure.savefig(buf, format="png", dpi=80)
                plt.close(ax.figure)
            out += png_html(buf.getvalue(),
                            alt=f"precision-recall curves of {html.escape(str(self.name))}")
        return out + "</div>"

    def plot(self, ax=None, group="ds", title=None):
        """Precision-recall curves of the rows (needs matplotlib): solid with prediction,
        dashed without, one colour per value of ``group`` (a column, or None). Rows of the
        controls (``input`` word images or blurred) are left out of the plot.

        Returns
        -------
        matplotlib.axes.Axes
        """
        entries = []
        for row, curve in zip(self.rows, self.curves):
            if row.get("input") in ("word images", "blurred"):
                continue
            label = ", ".join(f"{k}={_short(v)}" for k, v in row.items()
                              if k not in _NOT_IN_LABELS and v is not None)
            predicted = (row["input"] == "predicted" if "input" in row
                         else bool(row.get("prediction", True)))
            entries.append({"curve": curve, "ds": row.get(group) if group else None,
                            "predicted": predicted,
                            "label": label + (" (prediction)" if predicted else " (direct)")})
        return plot_precision_recall(entries, ax=ax, title=title or self.name)


_NOT_IN_LABELS = ("max_f", "recall_at_100", "prediction", "seconds", "vs_best_direct", "sigma",
                  "input", "vs_word_images", "vs_blur", "fit_seconds", "n_words_",
                  "average_precision", "recall_at_1", "recall_at_5", "recall_at_10")


def _cell(v):
    """A value as the tables show it: floats with three decimals, booleans yes/no."""
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return f"{v:.3f}"
    try:
        return str(v)
    except Exception:  # an object whose __str__ fails: the table still shows
        return f"<{type(v).__name__}>"


def _short(v):
    return f"{v:g}" if isinstance(v, float) else str(v)
