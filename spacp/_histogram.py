"""The compiled kernel of the Lab histograms (orchestrated by :mod:`spacp.descriptors`)."""

from numba import njit


@njit(cache=True, nogil=True)
def histogram_counts(lab, labels, los, scales, bins, counts):
    """Add every pixel to its label's bin of each channel: ``counts[label, c * bins + b]``."""
    h, w = labels.shape
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            for c in range(3):
                b = int((lab[y, x, c] - los[c]) * scales[c])
                b = min(max(b, 0), bins - 1)
                counts[k, c * bins + b] += 1
