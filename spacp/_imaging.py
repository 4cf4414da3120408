"""Small image utilities without matplotlib: grids of images with labels."""

import cv2
import numpy as np


def image_grid(rows, col_labels=None, row_labels=None, gap=4, background=255):
    """Tile uint8 RGB images into one image, with optional column and row labels.

    Parameters
    ----------
    rows : list of list of ndarray
        ``rows[i][j]`` is the image in row ``i``, column ``j`` (uint8 RGB, any sizes; each
        cell is as large as the largest image). No image at all gives a small picture
        saying "empty".
    col_labels, row_labels : list of str, optional
    gap : int, default=4
        Pixels between cells.

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from spacp._imaging import image_grid
    >>> tile = np.zeros((10, 20, 3), np.uint8)
    >>> image_grid([[tile, tile], [tile, tile]], col_labels=["a", "b"]).shape[2]
    3
    """
    rows = [list(row) for row in rows]
    if not any(rows):  # an empty sequence or dataset: a picture that says so
        out = np.full((40, 160, 3), background, np.uint8)
        cv2.putText(out, "empty", (50, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1,
                    cv2.LINE_AA)
        return out
    ch = max(im.shape[0] for row in rows for im in row)
    cw = max(im.shape[1] for row in rows for im in row)
    ncols = max(len(row) for row in rows)
    scale = max(0.35, min(1.0, cw / 400))
    text_h = int(22 * scale) + 6 if col_labels else 0
    text_w = int(9 * scale * max((len(str(s)) for s in row_labels), default=0)) + 8 if row_labels else 0
    H = text_h + len(rows) * (ch + gap) + gap
    W = text_w + ncols * (cw + gap) + gap
    out = np.full((H, W, 3), background, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for j, label in enumerate(col_labels or []):
        x = text_w + gap + j * (cw + gap)
        cv2.putText(out, str(label), (x, text_h - 6), font, 0.6 * scale, (0, 0, 0), 1, cv2.LINE_AA)
    for i, row in enumerate(rows):
        y = text_h + gap + i * (ch + gap)
        if row_labels:
            cv2.putText(out, str(row_labels[i]), (4, y + ch // 2), font, 0.5 * scale, (0, 0, 0), 1,
                        cv2.LINE_AA)
        for j, im in enumerate(row):
            im = np.asarray(im)
            if im.ndim == 2:
                im = np.repeat(im[:, :, None], 3, axis=2)
            x = text_w + gap + j * (cw + gap)
            out[y:y + im.shape[0], x:x + im.shape[1]] = im
    return out
