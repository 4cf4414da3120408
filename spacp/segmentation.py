"""SLIC superpixels: :class:`~spacp.SuperpixelSegmenter` and :func:`~spacp.segmentation.segment` (giving
:class:`~spacp.types.Segmentation`, defined in :mod:`spacp.types` and exported here too).

Every backend receives the same input, the image in CIE Lab as float32 with L in [0, 100]
(grey images are Lab with a = b = 0), and the same ``compactness`` m in the same distance
``D**2 = d_lab**2 + (d_xy / S)**2 * m**2`` (S the grid step): OpenCV's SLIC uses exactly this
distance with its ``ruler`` = m; scikit-image's ``slic`` first rescales its input by the
global intensity range R, so it is given m / R, which leaves the same distance up to a
constant factor. So m means the same on every backend and for grey and colour input
alike. Each backend's own way of turning a requested count into a grid is calibrated so
that the actual count lands near ``n_segments``; the count is reported per image.
Afterwards every segmentation is relabelled so that its labels are 0..n-1 and every
segment is 4-connected.
"""


import cv2
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context
from sklearn.utils._param_validation import StrOptions, validate_parameter_constraints

from . import _slic
from ._parallel import parallel_map
from ._pixels import prepare
from ._progress import Progress
from ._validation import N_JOBS_CONSTRAINT, IntInterval, RealInterval, check_images
from .types import Segmentation

__all__ = ["Segmentation", "SuperpixelSegmenter", "segment", "BACKENDS"]

#: the segmentation backends; "spacp" is spacp's compiled SLIC, the default
BACKENDS = ("spacp", "opencv-slic", "opencv-slico", "skimage")


def _opencv(lab, n_segments, compactness, max_iter, algorithm):
    h, w = lab.shape[:2]
    step = np.sqrt(h * w / n_segments)
    # the integer region size whose grid count is closest to the request
    candidates = {max(1, int(np.floor(step))), max(1, int(np.ceil(step)))}
    size = min(candidates, key=lambda r: abs(np.ceil(w / r) * np.ceil(h / r) - n_segments))
    # OpenCV's SLIC (4.x) crashes the process past twice the short side (SLICO at it):
    # fewer superpixels than that allows are not drawn on a narrow image
    size = min(size, max(1, 2 * min(h, w) - 1))
    sp = cv2.ximgproc.createSuperpixelSLIC(lab, algorithm, int(size), float(compactness))
    sp.iterate(int(max_iter))
    sp.enforceLabelConnectivity(25)
    return sp.getLabels()


def _skimage_grid_count(h, w, n):
    from skimage.util import regular_grid  # light: scikit-image only for its backend

    slices = regular_grid((1, h, w), n)
    return int(np.prod([len(range(*s.indices(d))) for s, d in zip(slices, (1, h, w))]))


def _skimage(lab, n_segments, compactness, max_iter):
    from skimage.segmentation import slic  # light: scikit-image only for its backend

    h, w = lab.shape[:2]
    # scikit-image turns a request into a grid of its own; ask for the nearest grid
    tries = np.unique(np.round(n_segments * np.linspace(0.8, 1.25, 19)).astype(int))
    tries = tries[(tries >= 1) & (tries <= h * w)]
    n = min(tries, key=lambda t: abs(_skimage_grid_count(h, w, int(t)) - n_segments))
    # scikit-image rescales its input to [0, 1] by the global range R first; dividing m by R
    # keeps D = d_lab**2 + (d_xy / S)**2 * m**2 in Lab units (up to the factor 1 / R**2)
    span = float(lab.max() - lab.min()) or 1.0
    return slic(lab, n_segments=int(n), compactness=float(compactness) / span, max_num_iter=int(max_iter),
                convert2lab=False, enforce_connectivity=True, min_size_factor=0.25,
                start_label=0, channel_axis=-1)


#: the most SLIC iterations asked (SLIC converges in about 10; the compiled kernel counts
#: them in a machine int, which 2**63 wrapped)
MAX_SLIC_ITER = 1000
#: the largest compactness (a grid already; from about 1e19 its square overflows the
#: kernels' float32 distances, and every pixel went to one superpixel) and the smallest
#: (colour alone already; scikit-image divides by it, and overflowed from about 1e-300)
MAX_COMPACTNESS = 1e6
MIN_COMPACTNESS = 1e-6


def segment(image, n_segments=1000, compactness=10.0, backend="spacp", max_iter=5):
    """Segment one image into SLIC superpixels.

    Parameters
    ----------
    image : ndarray
        The image: uint8, uint16 or float in [0, 1]; grey ``(H, W)`` or RGB ``(H, W, 3)``.
    n_segments : int, default=1000
        The requested number of superpixels; the actual number is close to it (within a
        few percent on 854x480 frames) and is reported as ``n_segments`` of the result.
    compactness : float, default=10.0
        SLIC's m, in Lab units (L in [0, 100]): larger is more regular; from 1e-6 to 1e6.
    backend : {"spacp", "opencv-slic", "opencv-slico", "skimage"}, default="spacp"
    max_iter : int, default=5
        SLIC iterations, at most 1,000 (see :class:`SuperpixelSegmenter`).

    Returns
    -------
    Segmentation

    Examples
    --------
    >>> import numpy as np
    >>> from spacp.segmentation import segment
    >>> rng = np.random.default_rng(0)
    >>> image = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    >>> seg = segment(image, n_segments=12, backend="opencv-slic")
    >>> int(seg.labels.min()), bool(seg.n_segments == seg.labels.max() + 1)
    (0, True)
    """
    validate_parameter_constraints(  # the segmenter's own checks, in one place
        {k: SuperpixelSegmenter._parameter_constraints[k]
         for k in ("n_segments", "compactness", "backend", "max_iter")},
        {"n_segments": n_segments, "compactness": compactness, "backend": backend,
         "max_iter": max_iter}, caller_name="segment")
    images, _ = check_images(image)
    if len(images) != 1:
        raise ValueError(f"segment takes one image, got {len(images)} (a list or a stack of "
                         "images): use SuperpixelSegmenter().transform for several")
    (image,) = images
    return _segment_pixels(prepare(image), None, n_segments, compactness, backend, max_iter)


def segment_prepared(segmenter, pixels, index=None):
    """Package-internal: the segmentation of one image already checked and converted
    (:class:`spacp._pixels.Pixels`), with the parameters of ``segmenter``, so that a
    pipeline validates an image once and converts it to float and Lab once. A segmenter
    of another kind (or one whose ``transform`` is overridden) is asked through its own
    ``transform``, which must return a :class:`~spacp.types.Segmentation` of the image."""
    if type(segmenter).transform is not SuperpixelSegmenter.transform:
        seg = segmenter.transform(pixels.image)
        if not isinstance(seg, Segmentation) or seg.labels.shape != pixels.shape:
            raise ValueError(f"{type(segmenter).__name__}.transform(image) must return a "
                             f"Segmentation of the image ({pixels.shape[1]}x{pixels.shape[0]}),"
                             f" got {type(seg).__name__}")
        return seg
    return _segment_pixels(pixels, index, segmenter.n_segments, segmenter.compactness,
                           segmenter.backend, segmenter.max_iter)


def _segment_image(image, index, n_segments, compactness, backend, max_iter):
    return _segment_pixels(prepare(image), index, n_segments, compactness, backend, max_iter)


def check_pixel_count(n_segments, shape, index=None):
    """Package-internal: a ValueError when an image of ``shape`` has fewer pixels than
    ``n_segments`` superpixels, naming image ``index``."""
    h, w = shape[:2]
    if n_segments > h * w:
        where = "the image" if index is None else f"image {index}"
        raise ValueError(
            f"n_segments={n_segments} is more than the {h * w} pixels of {where} ({w}x{h})"
        )


def _segment_pixels(pixels, index, n_segments, compactness, backend, max_iter):
    check_pixel_count(n_segments, pixels.shape, index)
    lab = pixels.lab
    if backend == "spacp":
        labels = _slic.slic(lab, n_segments, compactness, max_iter)
    elif backend == "opencv-slic":
        labels = _opencv(lab, n_segments, compactness, max_iter, cv2.ximgproc.SLIC)
    elif backend == "opencv-slico":
        labels = _opencv(lab, n_segments, compactness, max_iter, cv2.ximgproc.SLICO)
    elif backend == "skimage":
        labels = _skimage(lab, n_segments, compactness, max_iter)
    else:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend != "spacp":  # spacp's SLIC already returns connected labels 0..n-1
        labels, _ = _slic.enforce_connectivity(np.ascontiguousarray(labels, np.int32), 1)
    return Segmentation.from_labels(pixels.image, labels)


class SuperpixelSegmenter(TransformerMixin, BaseEstimator):
    """Segment images into SLIC superpixels (a scikit-learn transformer).

    ``transform(images)`` returns one :class:`~spacp.types.Segmentation` per image: the label map
    (labels 0..n-1, every segment connected), the actual number of segments and every
    segment's area, centroid and bounding box. It is stateless: ``fit`` only validates
    the parameters.

    Parameters
    ----------
    n_segments : int, default=1000
        Requested superpixels per image (the paper's default; 2,500 was its best). The
        actual count is reported per image. With the default backend it lands within a
        few percent of the request on 854x480 frames; it is farther on tiny images and
        with OpenCV's integer region sizes, whose side spacp keeps below twice the image's
        short side (past it OpenCV 4 crashes the process), so that a narrow image asked
        for very few superpixels gets more.
    compactness : float, default=10.0
        SLIC's m in Lab units (L in [0, 100]), the same meaning on every backend and for
        grey and colour images; from 1e-6 (colour alone) to 1e6 (a regular grid already).
    backend : {"spacp", "opencv-slic", "opencv-slico", "skimage"}, default="spacp"
        "spacp" is spacp's compiled SLIC (numba): the same algorithm as the others, chosen
        as the default because it is the fastest with equal boundary adherence (see
        docs/superpixels.md for the measurement).
    max_iter : int, default=5
        SLIC iterations, from 1 to 1,000. Measured on the shared 854x480 frames, 5
        iterations instead of the customary 10 lose 0.004 to 0.006 of boundary recall
        (0.864 vs 0.868 at 1,000 superpixels, 0.942 vs 0.948 at 2,500) and halve the time
        (docs/superpixels.md).
    n_jobs : int or None, default=None
        Images segmented in parallel through joblib (``-1``: all cores).
    verbose : int, default=0
        A progress bar on stderr when > 0 (as every spacp estimator).

    Examples
    --------
    >>> import numpy as np
    >>> from spacp import SuperpixelSegmenter
    >>> from spacp.datasets import make_route
    >>> frames = make_route(n_frames=2, image_size=(60, 107), random_state=0)["summer"]
    >>> segs = SuperpixelSegmenter(n_segments=100).fit_transform(frames)
    >>> len(segs), all(80 <= s.n_segments <= 120 for s in segs)
    (2, True)
    """

    _spacp_state = {}  # no fitted state: the parameters are the model

    _parameter_constraints = {
        "n_segments": [IntInterval(1, None, closed="left")],
        "compactness": [RealInterval(MIN_COMPACTNESS, MAX_COMPACTNESS, closed="both")],
        "backend": [StrOptions(set(BACKENDS))],
        "max_iter": [IntInterval(1, MAX_SLIC_ITER, closed="both")],
        "n_jobs": N_JOBS_CONSTRAINT,
        "verbose": ["verbose"],
    }

    def __init__(self, n_segments=1000, compactness=10.0, backend="spacp", max_iter=5,
                 n_jobs=None, verbose=0):
        self.n_segments = n_segments
        self.compactness = compactness
        self.backend = backend
        self.max_iter = max_iter
        self.n_jobs = n_jobs
        self.verbose = verbose

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X=None, y=None):
        """Validate the parameters (nothing is learned); returns self.

        Parameters
        ----------
        X, y : ignored

        Returns
        -------
        self

        Examples
        --------
        >>> from spacp import SuperpixelSegmenter
        >>> SuperpixelSegmenter(n_segments=50).fit().n_segments
        50
        """
        return self

    def transform(self, X):
        """Segment every image.

        Parameters
        ----------
        X : image or collection of images
            One image (a grey ``(H, W)`` or RGB ``(H, W, 3)`` array) or a list, tuple,
            :class:`~spacp.datasets.ImageSequence` or ``(n, H, W, 3)`` array of images, of
            dtype uint8, uint16 or float in [0, 1]. Sizes may differ between images.

        Returns
        -------
        Segmentation or list of Segmentation
            One per image; a single Segmentation if a single image was passed.

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import SuperpixelSegmenter
        >>> grey = np.linspace(0, 1, 50 * 80).reshape(50, 80)
        >>> SuperpixelSegmenter(n_segments=20).transform(grey).n_segments
        20
        """
        self._validate_params()
        images, single = check_images(X, "X")
        args = (self.n_segments, self.compactness, self.backend, self.max_iter)
        with Progress(len(images), "segment", enabled=self.verbose > 0) as bar:
            out = parallel_map(_segment_image, ((im, i) + args for i, im in enumerate(images)),
                               self.n_jobs, progress=bar)
        return out[0] if single else out

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.requires_fit = False
        tags.input_tags.two_d_array = False
        return tags
