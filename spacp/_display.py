"""Pictures for notebooks: what the ``_repr_png_`` and ``_repr_html_`` of spacp's types draw.

Nothing here runs unless a notebook (or a caller) asks for a picture; PNGs are encoded with
OpenCV, so no picture but a plot needs matplotlib.
"""

import base64
import html

import cv2
import numpy as np

#: pictures of small frames are enlarged (nearest neighbour) to about this many pixels wide
_DISPLAY_WIDTH = 320
#: no side of a frame's picture is longer than this: larger frames are shrunk (and small
#: ones enlarged no further), so a picture stays small whatever the frames
_DISPLAY_MAX = 640


def encode_png(rgb):
    """PNG bytes of a uint8 RGB (or grey) image."""
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim == 3:
        rgb = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", rgb)
    if not ok:  # pragma: no cover - OpenCV encodes every uint8 image
        raise ValueError(f"could not encode an image of shape {rgb.shape} as PNG")
    return buf.tobytes()


def png_html(png, alt=""):
    """An ``<img>`` element holding PNG bytes."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _resample(array, height, width):
    """``array`` resampled (nearest) to ``height`` x ``width`` by index arithmetic (works
    for any dtype: labels as well as pixels)."""
    rows = (np.arange(height) * array.shape[0]) // height
    cols = (np.arange(width) * array.shape[1]) // width
    return array[rows][:, cols]


def enlarge(rgb, labels=None):
    """A frame fitted for a notebook's picture, and the label map the same way: small
    frames enlarged by a whole factor (nearest) to about ``_DISPLAY_WIDTH`` pixels wide,
    neither side beyond ``_DISPLAY_MAX``; large frames shrunk (nearest) so that the longer
    side is ``_DISPLAY_MAX``. The work is bounded by the picture's size, not the frame's."""
    rgb = np.asarray(rgb)
    h, w = max(1, rgb.shape[0]), max(1, rgb.shape[1])
    if max(h, w) > _DISPLAY_MAX:
        scale = _DISPLAY_MAX / max(h, w)
        size = max(1, round(h * scale)), max(1, round(w * scale))
        rgb = _resample(rgb, *size)
        if labels is not None:
            labels = _resample(np.asarray(labels), *size)
        return rgb, labels
    factor = max(1, min(_DISPLAY_WIDTH // w, _DISPLAY_MAX // h))
    if factor > 1:
        rgb = np.repeat(np.repeat(rgb, factor, axis=0), factor, axis=1)
        if labels is not None:
            labels = np.repeat(np.repeat(labels, factor, axis=0), factor, axis=1)
    return rgb, labels


def boundaries(rgb, labels, colour=(255, 220, 0)):
    """``rgb`` with the pixels where the label changes (to the right or below) drawn."""
    out = rgb.copy()
    out[boundary_mask(labels)] = colour
    return out


def boundary_mask(labels):
    """Boolean mask of the pixels whose right or lower neighbour has another label
    (:func:`spacp.plotting.segmentation_boundaries`)."""
    labels = np.asarray(labels)
    edge = np.zeros(labels.shape, bool)
    edge[:, :-1] |= labels[:, :-1] != labels[:, 1:]
    edge[:-1, :] |= labels[:-1, :] != labels[1:, :]
    return edge


def word_colours(words):
    """A colour for every word id, the same in every picture (hue by the golden ratio)."""
    words = np.asarray(words, np.int64)
    hue = ((words * 0.6180339887) % 1.0 * 180).astype(np.uint8)
    sat = (150 + (words * 37) % 106).astype(np.uint8)
    val = (170 + (words * 53) % 86).astype(np.uint8)
    hsv = np.stack([hue, sat, val], axis=-1)[None]
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]


def _as_1d(values, dtype):
    """A 1-D array of whatever a Matches field holds (None, a scalar, a ragged list...):
    entries that are not numbers become NaN (scores) or stay objects (indices)."""
    try:
        return np.atleast_1d(np.asarray(values, dtype=dtype)).ravel()
    except (TypeError, ValueError):
        if values is None:
            return np.zeros(0, dtype)
        out = []
        for v in (values if hasattr(values, "__iter__") else [values]):
            try:
                out.append(dtype(v) if dtype is float else v)
            except (TypeError, ValueError):
                out.append(np.nan if dtype is float else v)
        return np.asarray(out, dtype=float if dtype is float else object)


def matches_html(matches, rows=5):
    """A compact summary of a :class:`~spacp.place_recognition.Matches` (whatever its
    fields hold: a display never raises)."""
    index = _as_1d(getattr(matches, "index", None), object)
    score = _as_1d(getattr(matches, "score", None), float)
    has = ~np.isnan(score)
    n = min(len(index), len(score))
    cells = []
    for i in range(min(rows, n)):
        match, value = ((html.escape(str(index[i])), f"{score[i]:.4g}") if has[i]
                        else ("-", "no candidate"))
        cells.append(f"<tr><td>{i}</td><td>{match}</td><td>{value}</td></tr>")
    head = "".join(cells)
    stats = (f"score min {np.min(score[has]):.4g}, median {np.median(score[has]):.4g}, "
             f"max {np.max(score[has]):.4g}" if has.any() else "no scores")
    odd = ("" if len(index) == len(score) else
           f" (<b>index has {len(index)} entries but score {len(score)}</b>)")
    return (f"<div><b>Matches</b>: {len(index)} queries, {int(has.sum())} with a candidate"
            f"{odd}; {stats}<table><tr><th>query</th><th>database</th><th>score</th></tr>"
            f"{head}</table>{'…' if n > rows else ''}</div>")
