"""Pictures. matplotlib is imported here only, and only when a function is called.

Install it with ``pip install "spacp[plot]"``.
"""

import numpy as np

from ._display import boundary_mask
from ._imaging import image_grid
from ._pixels import to_float_rgb, to_rgb_uint8
from ._validation import check_image

__all__ = ["plot_precision_recall", "prediction_montage", "show_segmentation",
           "segmentation_boundaries"]


def _pyplot():
    try:
        import matplotlib.pyplot as plt  # optional: spacp[plot]
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "spacp.plotting needs matplotlib: pip install 'spacp[plot]'"
        ) from None
    return plt


def prediction_montage(predictor, queries, targets, n_rows=4):
    """The paper's Fig. 9 as one image (no matplotlib needed): for a few queries spread
    over the sequence, the query, its word image, its prediction and the real target.

    Parameters
    ----------
    predictor : AppearanceChangePredictor
        Fitted.
    queries, targets : sequences of images
        Source-condition images and the same places under the target condition.
    n_rows : int, default=4

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)

    Examples
    --------
    >>> from spacp import AppearanceChangePredictor
    >>> from spacp.datasets import make_route
    >>> from spacp.plotting import prediction_montage
    >>> route = make_route(n_frames=6, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> acp = AppearanceChangePredictor(random_state=0).set_params(
    ...     segmenter__n_segments=60, vocabulary__n_words=16).fit(route["summer"], route["winter"])
    >>> prediction_montage(acp, route["summer"], route["winter"], n_rows=2).dtype
    dtype('uint8')
    """
    idx = np.unique(np.linspace(0, len(queries) - 1, n_rows).astype(int))
    q = [queries[int(i)] for i in idx]
    t = [targets[int(i)] for i in idx]
    rows = [[to_rgb_uint8(im) for im in r]
            for r in zip(q, predictor.word_images(q), predictor.predict(q), t)]
    return image_grid(rows, col_labels=["query", "its word image", "prediction", "real target"],
                      row_labels=[f"frame {i}" for i in idx])


def segmentation_boundaries(labels):
    """Boolean mask of the pixels on a superpixel boundary (right or lower neighbour differs).

    Parameters
    ----------
    labels : ndarray of int, shape (H, W)

    Returns
    -------
    ndarray of bool, shape (H, W)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.plotting import segmentation_boundaries
    >>> segmentation_boundaries(np.array([[0, 0, 1], [0, 0, 1]])).astype(int).tolist()
    [[0, 1, 0], [0, 1, 0]]
    """
    return boundary_mask(labels)


def show_segmentation(image, segmentation, ax=None, color=(1.0, 0.0, 0.0), title=None):
    """Draw an image with its superpixel boundaries in red, as the paper's Fig. 4.

    Parameters
    ----------
    image : ndarray
        The image: uint8, uint16 or float in [0, 1]; grey or RGB.
    segmentation : Segmentation or ndarray of int
        A :class:`~spacp.Segmentation` of the image, or its label map.
    ax : matplotlib Axes, optional
        Drawn into a new figure if not given.
    color : RGB tuple in [0, 1], default=(1, 0, 0)
    title : str, optional
        Default: the number of superpixels.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> from spacp import SuperpixelSegmenter
    >>> from spacp.plotting import show_segmentation
    >>> image = np.zeros((40, 60, 3)); image[:, 30:] = 0.8
    >>> seg = SuperpixelSegmenter(n_segments=6).transform(image)
    >>> ax = show_segmentation(image, seg)
    >>> ax.get_title()
    '6 superpixels'
    """
    plt = _pyplot()
    labels = getattr(segmentation, "labels", segmentation)
    labels = np.asarray(labels)
    rgb = to_float_rgb(check_image(image))
    if labels.shape != rgb.shape[:2]:
        raise ValueError(
            f"the segmentation is {labels.shape[1]}x{labels.shape[0]} but the image is "
            f"{rgb.shape[1]}x{rgb.shape[0]}"
        )
    rgb[segmentation_boundaries(labels)] = color
    if ax is None:
        h, w = labels.shape
        _, ax = plt.subplots(figsize=(8, 8 * h / w))
    ax.imshow(rgb, interpolation="nearest")
    ax.set_axis_off()
    n = int(labels.max()) + 1
    ax.set_title(f"{n} superpixels" if title is None else title)
    return ax


def plot_precision_recall(curves, ax=None, title=None):
    """Precision-recall curves as the paper's Fig. 10 to 15 draw them.

    Solid lines with prediction, dashed without; one colour per sequence length ds.

    Parameters
    ----------
    curves : list of dict
        Each with ``"curve"`` (a :class:`~spacp.metrics.PRCurve`) and optionally ``"ds"``
        (the colour group), ``"predicted"`` (bool: solid if True), ``"linestyle"`` (any
        matplotlib style, overriding the one ``predicted`` gives) and ``"label"``.
    ax : matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> from spacp.metrics import PRCurve
    >>> from spacp.plotting import plot_precision_recall
    >>> c = PRCurve(np.array([1.0, 0.8]), np.array([0.0, 0.5]), np.array([np.inf, 0.0]))
    >>> ax = plot_precision_recall([{"curve": c, "ds": 10, "predicted": True},
    ...                             {"curve": c, "ds": 10, "predicted": False}])
    >>> [line.get_linestyle() for line in ax.get_lines()]
    ['-', '--']
    """
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4.5))
    groups = sorted({c.get("ds") for c in curves}, key=lambda v: (v is None, v))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for entry in curves:
        curve = entry["curve"]
        colour = colours[groups.index(entry.get("ds")) % len(colours)]
        predicted = entry.get("predicted", True)
        label = entry.get("label")
        if label is None:
            label = ("" if entry.get("ds") is None else f"ds={entry['ds']} ") + (
                "with prediction" if predicted else "without prediction")
        style = entry.get("linestyle", "-" if predicted else "--")
        ax.plot(curve.recall, curve.precision, linestyle=style, color=colour, label=label)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    return ax
