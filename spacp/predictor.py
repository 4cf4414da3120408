"""SP-ACP: the appearance change predictor, composed of the four stages (no algorithm here)."""

import copy
import numbers
import os
import sys

import numpy as np
import scipy.sparse
from joblib import effective_n_jobs
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context, clone
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import HasMethods, StrOptions, validate_parameter_constraints
from sklearn.utils.validation import check_is_fitted

from ._image_features import _features
from ._model_format import Array, ArrayList, Nested, NestedList, Transient, params_before
from ._parallel import parallel_map
from ._pixels import from_float, to_float_rgb, to_uint8
from ._preprocess import still_flags
from ._progress import Progress
from ._training import fit_streaming
from ._validation import (
    N_JOBS_CONSTRAINT,
    RANDOM_STATE_CONSTRAINT,
    IntInterval,
    RealInterval,
    as_memory,
    check_images,
    image_shapes,
    patches_in_unit_range,
    select_images,
)
from .descriptors import SuperpixelDescriptor
from .dictionary import TranslationDictionary
from .segmentation import SuperpixelSegmenter, check_pixel_count
from .synthesis import paint
from .types import WordMap
from .vocabulary import (
    HierarchicalVocabulary,
    _PatchSums,
    _run_params,
    image_patch_sums,
    patch_terms,
    quantiser,
    word_sums,
)

__all__ = ["AppearanceChangePredictor"]

MAX_VOCABULARIES = 64  # members a predictor (and a model file) may hold
MAX_NEIGHBORS = 64  # the most words a soft assignment mixes (n_neighbors)
# the fitted members after the first, one list each
_EXTRAS = ("extra_vocabularies_source_", "extra_vocabularies_target_", "extra_dictionaries_")
PAINTINGS = ("translation", "aligned", "calibrated")  # the values of the painting parameter
_NO_ALIGNED = ("painting={painting!r} needs the aligned patches of the training pairs, which "
               "this predictor does not hold ({why}): fit it again to paint {painting} "
               "(painting='translation' predicts as it is)")
# the calibrated painting's guard against a division by a black full-mass mix (a level of
# an 8-bit image, in the patches' [0, 1])
_CALIBRATION_EPS = np.float32(1 / 255)

# the paper's Table II settings: what None means for every stage
_DEFAULTS = {
    "segmenter": lambda: SuperpixelSegmenter(n_segments=1000),
    "descriptor": lambda: SuperpixelDescriptor(),
    "vocabulary": lambda: HierarchicalVocabulary(n_words=10000, depth=4),
    "dictionary": lambda: TranslationDictionary(mass=1.0),
}


def _check_segment_count(segmenter, images, name):
    """Every image of a checked list holds at least the segmenter's ``n_segments`` pixels,
    named by its index before any work (the per-image error, deep in the workers, names
    none; a lazy sequence's frames are checked as they load, and a segmenter of your own
    counts as it does)."""
    n = getattr(segmenter, "n_segments", None)
    if not isinstance(images, list) or not isinstance(n, numbers.Integral):
        return
    for i, image in enumerate(images):
        try:
            check_pixel_count(n, image.shape, i)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None


def _features_of_frame(segmenter, descriptor, memory, images, index):
    return _features(segmenter, descriptor, memory, images[index])


def _render_image(segmenter, descriptor, memory, trees, tables, dither, n_neighbors, image):
    """One image, start to end where this runs: superpixels and descriptors (through the
    cache), their words, and the patches ``table[word]`` painted into the superpixels (one
    painting a member, ``trees[k]`` and ``tables[k]``, averaged), returned in the image's
    dtype (integers by ordered dithering with ``dither``). With ``n_neighbors`` above 1, a
    superpixel's patch is the kernel-weighted mix of its nearest words' (:func:`_soft_mix`)."""
    f = _features(segmenter, descriptor, memory, image)
    painted = None
    for tree, table in zip(trees, tables):
        if n_neighbors == 1:
            layer = paint(f.segmentation, table, tree.predict(f))
        else:
            # a member of fewer words than n_neighbors (a small fit's tree) mixes them
            # all: the table holds a row a source word
            k = min(n_neighbors, len(table))
            layer = paint(f.segmentation, _soft_mix(table, *tree.kneighbors(f, k)))
        if painted is None:
            painted = layer
        else:
            painted += layer
    if len(trees) > 1:
        painted /= np.float32(len(trees))
    return from_float(painted, like=image, dither=dither)


def soft_weights(distances):
    """Package-internal: the weight of every superpixel's nearest words in a soft
    assignment, from their distances (one row a superpixel of one image, nearest first):
    ``exp(-(d_j^2 - d_1^2) / h^2)``, normalised to sum to 1 over the row, with ``h^2``
    half the median over the image's superpixels of ``d_1^2``, the image's typical
    squared distance to its nearest word (where that is 0, the words at the nearest
    distance share the weight)."""
    d2 = np.square(np.asarray(distances, np.float64))
    lift = d2 - d2[:, :1]
    h2 = 0.5 * float(np.median(d2[:, 0])) if len(d2) else 0.0
    w = np.exp(-lift / h2) if h2 > 0 else (lift == 0).astype(np.float64)
    return w / w.sum(axis=1, keepdims=True)


def _soft_mix(table, distances, words):
    """Every superpixel's patch: its nearest words' rows of ``table`` mixed with
    :func:`soft_weights`, as one sparse product (a row of weights a superpixel, nonzero at
    its words: the table's rows are read where they are, never gathered into a
    (superpixels, k, patch) block)."""
    words = np.asarray(words, np.intp)
    n, k = words.shape
    w = soft_weights(distances).astype(np.float32)
    weights = scipy.sparse.csr_matrix((w.ravel(), words.ravel(), np.arange(0, n * k + 1, k)),
                                      shape=(n, len(table)))
    out = weights @ table.reshape(len(table), -1)
    return np.ascontiguousarray(out, dtype=np.float32).reshape((n,) + table.shape[1:])


def _render_frame(segmenter, descriptor, memory, trees, tables, dither, n_neighbors, images,
                  index):
    return _render_image(segmenter, descriptor, memory, trees, tables, dither, n_neighbors,
                         images[index])


def _aligned_sums(size, n_words, pairs):
    """The aligned patch sums of a few pairs ``(source segmentation, target image, the
    source words of every member)``, by member: the target image's patches under the source
    superpixels, computed once a pair, summed by every member's words (the in-memory fit's
    counterpart of what pass 2 of the streamed fit sums)."""
    out = [[] for _ in n_words]
    for segmentation, target, words in pairs:
        terms = patch_terms(segmentation, size, target)
        for m, w in enumerate(words):
            out[m].append(word_sums(terms, np.asarray(w)))
    return out


def _aligned_patches(sums, fallback=None):
    """Every source word's aligned patch from its sums (a ``_PatchSums``): its own for a
    word seen in training, else that of its fallback word (``fallback``: the dictionary's
    ``source_fallback_``, the rule the translation follows); a fallback of -1, where the
    translation takes the overall target distribution, takes the mean aligned patch of
    all the training superpixels (the aligned patches weighted by their mask weights).
    Without a fallback, a word no superpixel covered takes that mean."""
    table = sums.patches()
    if fallback is None:
        fallback = np.where(sums.weight.sum(axis=1) > 0, np.arange(len(table)), -1)
    fallback = np.asarray(fallback, np.int64)
    rows = np.where(fallback >= 0, fallback, len(table))
    return np.concatenate([table, sums.pooled().patches()])[rows]


def _with_source_share(tables, members, share):
    """``tables`` (a patch table a member) with ``share`` of every member's own source word
    patches mixed in: ``(1 - share) * table + share * source word patches``."""
    share = float(share)
    out = []
    for k, (table, (source, _, _)) in enumerate(zip(tables, members)):
        own = getattr(source, "word_patches_", None)
        if not isinstance(own, np.ndarray) or own.shape != table.shape:
            which = "vocabulary_source_" if k == 0 else \
                f"extra_vocabularies_source_[{k - 1}]"
            held = "no word_patches_" if own is None else \
                f"word_patches_ of shape {np.shape(own)}"
            raise ValueError(f"source_share={share:g} mixes in the source words' own patches, "
                             f"but {which} holds {held} where the painting's table is "
                             f"{table.shape}; use source_share=0")
        out.append(((1 - share) * table + share * own).astype(np.float32, copy=False))
    return out


def _streams(vocabulary, dictionary):
    """Whether fit can stream the pairs: spacp's own vocabulary and dictionary (whose
    ``fit`` the two passes reproduce), not a subclass that changes them."""
    return (getattr(type(vocabulary), "_fit", None) is HierarchicalVocabulary._fit
            and getattr(type(vocabulary), "fit_transform", None)
            is HierarchicalVocabulary.fit_transform
            and getattr(type(dictionary), "fit", None) is TranslationDictionary.fit)


def _count_every_pair(vocabulary, maps):
    """A spacp vocabulary fitted on some of the pairs (``still_out_of="vocabularies"``, in
    memory): its word counts and word patches made again from ``maps``, every pair's words,
    image by image in order as the streamed fit adds them (a vocabulary of another kind,
    or words that are not WordMaps, keep what its own fit made)."""
    if not isinstance(vocabulary, HierarchicalVocabulary) or \
            not all(isinstance(m, WordMap) for m in maps):
        return
    counts = np.zeros(vocabulary.n_words_, np.int64)
    patches = _PatchSums(vocabulary.n_words_, vocabulary.patch_size)
    for m in maps:
        words = np.asarray(m.words)
        counts += np.bincount(words, minlength=len(counts))
        patches.add(*image_patch_sums(m.segmentation, words, vocabulary.patch_size))
    vocabulary._finish(counts, patches)


def _check_aligned(src, dst, why):
    """X and y of the same length, pair i of the same size (checked collections)."""
    if len(src) != len(dst):
        raise ValueError(f"X has {len(src)} images but y has {len(dst)}: {why}")
    for i, (a, b) in enumerate(zip(image_shapes(src), image_shapes(dst))):
        if a[:2] != b[:2]:
            raise ValueError(f"pair {i}: X[{i}] is {a[1]}x{a[0]} but y[{i}] is "
                             f"{b[1]}x{b[0]}; pairs must be pixel-aligned")


def _restore_run_params(members, dictionaries, vocabulary, dictionary):
    """Give the fitted members' vocabularies and dictionaries back the ``n_jobs`` and
    ``verbose`` of the stages they were cloned from: ``fit`` lends them its own for the
    fit, but a fitted part keeps no machine's cores or progress bars (a model fitted with
    ``n_jobs=-1`` would otherwise quantise on every core in each of a robot's prediction
    workers: the predictor's ``n_jobs`` is what bounds its cores). Only what was lent is
    set back (a part with nothing to give back, which may have no ``set_params``, is left
    alone)."""
    for stage, parts in ((vocabulary, [v for m in members for v in m[:2]]),
                         (dictionary, dictionaries)):
        own = _run_params(stage)
        for part in parts:
            mine = _run_params(part)
            back = {k: v for k, v in own.items() if k in mine and mine[k] != v}
            if back:
                part.set_params(**back)


class AppearanceChangePredictor(TransformerMixin, BaseEstimator):
    """Predict how images would look under another condition (SP-ACP).

    ``fit(X, y)`` learns from pixel-aligned pairs: ``X`` the source-condition images (say
    spring), ``y`` the same places under the target condition (winter). Every image is
    segmented into superpixels and described; one vocabulary per condition (clones of
    ``vocabulary``) turns descriptors into words and keeps a patch per word; the dictionary
    counts which source word covers the same pixels as which target word. ``predict(X)``
    segments and describes new source images, gives every superpixel its word, translates it
    (all translations weighted, or only those holding ``dictionary.mass`` of the probability)
    and paints the mixed target word patches into the superpixels.

    Parameters
    ----------
    segmenter : SuperpixelSegmenter or None
        None: ``SuperpixelSegmenter(n_segments=1000)`` (the paper's Table II). Any
        estimator whose ``transform(image)`` returns a :class:`~spacp.types.Segmentation`
        of the image works too.
    descriptor : SuperpixelDescriptor or None
        None: ``SuperpixelDescriptor()`` (Lab histogram, U-SURF, y: 159 dims). Any
        estimator whose ``transform(segmentation)`` returns one row per superpixel works
        too.
    vocabulary : HierarchicalVocabulary or None
        None: ``HierarchicalVocabulary(n_words=10000, depth=4)``; cloned once per condition.
    dictionary : TranslationDictionary or None
        None: ``TranslationDictionary(mass=1.0)``. Its ``mass`` is read at prediction time,
        so ``set_params(dictionary__mass=...)`` after ``fit`` is honoured.
    memory : str, path, joblib.Memory or None, default=None
        Caches every image's segmentation and descriptors on disk (keyed by the image and
        the segmenter and descriptor parameters), as scikit-learn's ``Pipeline(memory=)``:
        settings of a grid search that share them, and a run that was interrupted, do not
        segment an image twice; ``fit``'s second pass reads them back instead of computing
        them again, and a fit that was killed resumes from the images it had described.
    n_jobs : int or None
        Images processed in parallel through joblib; also, while ``fit`` builds the
        vocabularies (and quantises in this process), the threads of the vocabularies whose
        own ``n_jobs`` is None (the fitted ones keep their own; the images' workers, a
        prediction's and ``fit``'s, quantise with the vocabulary stage's own, one thread
        each for None). Results do not depend on it.
    verbose : int, default=0
        Progress bars on stderr when > 0.
    random_state : int, RandomState or None
        Seeds both vocabularies (each its own stream); None leaves the vocabulary's own.
    dither : bool, default=True
        How a prediction (and a word image) becomes the caller's integer dtype: ordered
        dithering (an 8 x 8 Bayer matrix of thresholds two levels wide, tiled from the
        top left, deterministic) when True, rounding when False. A prediction is a mix of word
        patches, smoother than a real frame: where it varies by less than a grey level,
        rounding makes whole blocks one flat level, which contrast-normalising matchers
        (SeqSLAM's patch normalisation maps a constant 8 x 8 block to 0, every other block
        to about 127) turn into the largest difference a frame can have; which blocks
        come out flat depended on the vocabularies' seed (docs/experiments.md, "The seed
        lottery"). Dithering keeps the float prediction's mean to 1/32 of a level and
        gives every 8 x 8 block at least two levels, even where the prediction is
        exactly one level; black and white too, so within half a level of them the
        clipping moves the mean (an exact black region becomes 0 and 1, mean 1/4 of a
        level, an exact white one the top level and the one below). Float outputs are
        never dithered, and uint16 ones are dithered at 16 bits: a matcher that brings
        either to uint8 (SeqSLAM does) rounds the dither away and makes the flat blocks
        again, so give it uint8 predictions (predict uint8 frames). Read at prediction
        time, as ``dictionary.mass``: ``set_params(dither=...)`` after ``fit`` is
        honoured (and checked there).
    n_vocabularies : int in [1, 64], default=1
        Members: pairs of a source and a target vocabulary, each pair seeded apart (from
        ``random_state``), each with its own dictionary, all fitted from one description
        of the training pairs. A prediction (and a word image) is the mean of the members'
        paintings, before dithering. With 1 the model is the paper's. A coarse vocabulary
        (a few hundred words) is a partition of appearance that depends on its k-means
        seed, and so does what a prediction from it gives a matcher; averaging members
        averages the partitions (docs/experiments.md, "The seed lottery": at 256
        superpixels and 256 words on fold 5, seeds 0-4 of three members spread 0.028 in
        SeqSLAM max F where one member's spread 0.060). Each member adds its k-means and its
        quantising, patch and counting pass to ``fit`` and its quantising and painting to
        ``predict``; the superpixels and descriptors are computed once. The first member
        is the model ``n_vocabularies=1`` fits with the same ``random_state``.
        :func:`spacp.experiments.default_predictor` takes 3 below the paper's 854x480
        frames.
    painting : {"translation", "aligned", "calibrated"}, default="translation"
        What a prediction paints into a superpixel of source word ``a``. "translation" is
        the paper's: the mix of the kept target words' patches, weighted by ``P(b | a)``
        under the dictionary's mass rule. "aligned" is not the paper's: ``a``'s *aligned
        patch*, the mean appearance of the target training images over ``a``'s own training
        superpixels (each superpixel's bounding box in the target image resized to P x P
        and masked, as a word patch is made from the source image); the mass-1.0
        translation in the limit of one target word a pixel, with no target vocabulary in
        the painting, so ``dictionary.mass`` is ignored. A source word never seen in
        training paints its ``dictionary_.source_fallback_`` word's aligned patch (-1: the
        mean of all the aligned patches, weighted by their mask weights). Every member
        paints its own aligned patches; the paintings are averaged, then dithered, as
        under "translation". Read at prediction time, as ``dither``: ``fit`` always
        computes the aligned patches (in the same pass as the word patches), so
        ``set_params(painting=...)`` after ``fit`` is honoured. Models fitted (and model
        files written) before the aligned patches existed hold none, and refuse
        "aligned": fit them again. docs/sp_acp.md, "Aligned painting". "calibrated" is
        not the paper's either: the translation calibrated to the aligned patches, ``a``'s
        aligned patch times the ratio, pixel by pixel, of its mixed target patch under the
        mass to its mixed target patch under mass 1.0 (each plus 1/255), clipped to
        [0, 1]. At mass 1.0 it is the aligned painting bit for bit; a lower mass sharpens
        it as it sharpens the translation. A coarse target word's patch is its mean over
        every superpixel it covered, most of which ``a`` never met; the ratio keeps what
        the mass changes and takes the level from ``a``'s own pixels (docs/sp_acp.md,
        "Calibrated painting"). Needs the aligned patches, as "aligned" does.
    source_share : float in [0, 1], default=0.0
        Not the paper's: the share of the source word's own patch (its word patch, the
        source condition's mean appearance, what :meth:`word_images` paints) in what a
        superpixel is painted with, ``(1 - source_share) * painting + source_share *
        source word patch``, every member with its own source words, before the members
        are averaged and dithered. 0 paints ``painting`` alone (the paper's, bit for bit);
        1 paints the word images. The painting is a conditional mean over the target
        words (or pixels) a source word covered in training, which depends on the target
        vocabulary's seed and the dictionary; the source word's own patch depends on the
        source vocabulary only (docs/sp_acp.md, "The source word's share"). Read at
        prediction time, as ``painting``.
    still_threshold : float in [0, 255] or None, default=None
        Not the paper's: leave the *still* training pairs out of ``fit``, the pairs where
        the camera stood (a train at a station films one scene for minutes). A pair is
        still when, in either condition, its image differs from the previous pair's by
        less than ``still_threshold`` grey levels (of 255) at the mean, on 32 x 64 grey
        thumbnails (:func:`spacp.datasets.still_frames`, whose default threshold is 2.0),
        so ``X`` and ``y`` must be in route order for it to find any; the first pair of a
        stop is kept, so that a stop trains as one pair. Every copy of a scene otherwise
        adds its superpixels to both vocabularies' k-means and its pixels to the
        dictionary and the patches, so a stop of 40 frames weighs one scene 40 times
        (docs/sp_acp.md, "Still training pairs"). None keeps every
        pair (the paper's). Finding them reads every pair once more (SeqSLAM-sized
        thumbnails, cheap beside describing them); ``still_pairs_`` lists them.
    still_out_of : {"fit", "vocabularies"}, default="fit"
        What the still pairs (``still_threshold``) are left out of: ``"fit"``, all of it
        (the model of the moving pairs alone); ``"vocabularies"``, the vocabularies'
        k-means only: their descriptors do not train the trees (nor count towards
        ``n_words="auto"``), but every pair is still described, given its words and
        counted into the word patches, the aligned patches and the dictionary, so a stop
        weighs one scene once in the partition and as long as it lasted in what is
        painted (docs/sp_acp.md, "Still training pairs"). Unused without a threshold.
    n_neighbors : int in [1, 64], default=1
        How a superpixel finds what it is painted with. 1: its word by the vocabulary
        tree's greedy descent, the paper's (bit for bit). Above 1, not the paper's, a soft
        assignment: the ``n_neighbors`` nearest words of its descriptor among every
        member's words (an exact search, :meth:`HierarchicalVocabulary.kneighbors`) and
        the mix of what ``painting`` paints for each (with ``source_share``), weighted by
        ``exp(-(d_j^2 - d_1^2) / h^2)`` from its distances ``d_j`` to them (nearest
        first), ``h^2`` half the median of ``d_1^2`` over the image's superpixels: the
        image's typical distance to its nearest word sets the kernel's width, so the
        weights do not depend on the descriptors' scale, and a superpixel's mix depends
        on the image's other superpixels through that one number only. A hard word is one
        cell of one k-means partition, and a vocabulary's seed draws which of many
        partitions of one quality it is (docs/experiments.md, "The partition is the
        seed's however well k-means converges"); a superpixel near a boundary between
        words is painted from both sides of it, so what a prediction gives a matcher
        depends less on where the boundaries fell (docs/sp_acp.md, "Soft assignment").
        Word images (:meth:`word_images`) are drawn the same way. Read at prediction
        time, as ``painting``: ``set_params`` after ``fit`` is honoured; every vocabulary
        needs a ``kneighbors`` method, and one with fewer than ``n_neighbors`` words (a
        small fit's tree can hold fewer than ``n_words``) mixes all of them. The search
        compares a descriptor with every word (matrix products of blocks of descriptors)
        where the descent compares ``depth x b`` centres. ``default_predictor`` takes 9
        below 854x480.

    Attributes
    ----------
    segmenter_, descriptor_ : the fitted stages
    vocabulary_source_, vocabulary_target_ : HierarchicalVocabulary
        The first member's.
    dictionary_ : TranslationDictionary
        The first member's.
    extra_vocabularies_source_, extra_vocabularies_target_ : list of HierarchicalVocabulary
        The other members' (``n_vocabularies - 1`` each; empty for one member).
    extra_dictionaries_ : list of TranslationDictionary
    aligned_patches_ : ndarray of float32, shape (n_source_words, P, P, 3) or None
        The first member's aligned patch of every source word (``painting="aligned"``
        and ``"calibrated"``; unseen words already hold their fallback's), P the source
        vocabulary's ``patch_size``; None in a model that does not hold them (one fitted before they
        existed, or made by :meth:`inverse`).
    extra_aligned_patches_ : list of ndarray of float32
        The other members' (``n_vocabularies - 1`` tables, each of its own source
        vocabulary's words; empty when ``aligned_patches_`` is None).
    still_pairs_ : ndarray of int64, shape (n_still_pairs,)
        The indices into ``X`` and ``y`` of the training pairs ``fit`` left out as still
        (``still_threshold``); empty when it is None or no pair was still.

    Notes
    -----
    ``fit`` streams the pairs in two passes, so that its memory does not grow with their
    number: each condition is described chunk by chunk into its vocabulary's training
    sample (at most ``vocabulary.max_samples`` descriptors), then the pairs are read again
    for the words, the word patches and the dictionary's counts. Between the passes the
    label maps are kept while they take at most 256 MB (both conditions); beyond that the
    second pass reads every image's features back from ``memory`` or computes them again.
    Below ``max_samples`` the model is bit for bit the one of fitting each stage on every
    image's features at once (docs/performance.md gives the memory model).

    The stages are cloned inside ``fit``; a default-constructed predictor already exposes
    their parameters (``segmenter__n_segments``, ``vocabulary__n_words``,
    ``dictionary__mass``, ...), so grid searches over them work as they are.

    Examples
    --------
    >>> from spacp import AppearanceChangePredictor
    >>> from spacp.datasets import make_route
    >>> route = make_route(n_frames=6, image_size=(48, 85), conditions=("summer", "winter"),
    ...                    random_state=0)
    >>> acp = AppearanceChangePredictor(random_state=0).set_params(
    ...     segmenter__n_segments=60, vocabulary__n_words=16)
    >>> acp = acp.fit(route["summer"], route["winter"])
    >>> predicted = acp.predict(route["summer"][:2])
    >>> len(predicted), predicted[0].shape, predicted[0].dtype
    (2, (48, 85, 3), dtype('uint8'))

    Rounding instead of dithering (``dither`` is read at prediction time, no refit): the
    two differ by at most one level a pixel.

    >>> import numpy as np
    >>> rounded = acp.set_params(dither=False).predict(route["summer"][0])
    >>> int(np.abs(rounded.astype(int) - predicted[0]).max())
    1

    The aligned painting (read at prediction time too): every source word painted with the
    winter frames' mean over its own training superpixels.

    >>> acp.aligned_patches_.shape == acp.vocabulary_source_.word_patches_.shape
    True
    >>> aligned = acp.set_params(painting="aligned", dither=True).predict(route["summer"][:2])
    >>> aligned[0].shape, bool(np.any(aligned[0] != predicted[0]))
    ((48, 85, 3), True)

    The calibrated painting: the aligned patches times the ratio of the mass's mix to the
    full mix, so at mass 1.0 the aligned painting itself.

    >>> mass = acp.get_params()["dictionary__mass"]
    >>> calibrated = acp.set_params(painting="calibrated", dictionary__mass=1.0)
    >>> bool(np.array_equal(calibrated.predict(route["summer"][0]), aligned[0]))
    True
    >>> _ = acp.set_params(dictionary__mass=mass)

    A share of the source word's own patch (read at prediction time too): at 1 the
    prediction is the word images.

    >>> shared = acp.set_params(painting="translation", source_share=1.0)
    >>> bool(np.array_equal(shared.predict(route["summer"][0]),
    ...                     shared.word_images(route["summer"][0])))
    True

    Leaving the still training pairs out (here a stop filmed as two more copies of the
    third pair): the model is the one of the moving pairs alone.

    >>> S, W = list(route["summer"]), list(route["winter"])
    >>> still = AppearanceChangePredictor(random_state=0, still_threshold=2.0).set_params(
    ...     segmenter__n_segments=60, vocabulary__n_words=16)
    >>> still.fit(S[:3] + [S[2]] * 2, W[:3] + [W[2]] * 2).still_pairs_.tolist()
    [3, 4]

    Or out of the vocabularies' k-means only: the trees are those of the moving pairs,
    and every pair is counted into the patches and the dictionary.

    >>> counted = still.set_params(still_out_of="vocabularies").fit(
    ...     S[:3] + [S[2]] * 2, W[:3] + [W[2]] * 2)
    >>> counted.still_pairs_.tolist(), int(counted.dictionary_.counts_.sum()) > 0
    ([3, 4], True)
    """

    _parameter_constraints = {
        "segmenter": [HasMethods(["transform"]), None],
        "descriptor": [HasMethods(["transform"]), None],
        "vocabulary": [HasMethods(["fit", "predict"]), None],
        "dictionary": [HasMethods(["fit", "translation_matrix"]), None],
        "memory": [None, str, os.PathLike, HasMethods(["cache"])],
        "n_jobs": N_JOBS_CONSTRAINT,
        "verbose": ["verbose"],
        "random_state": RANDOM_STATE_CONSTRAINT,
        "dither": ["boolean"],
        "n_vocabularies": [IntInterval(1, MAX_VOCABULARIES, closed="both")],
        "painting": [StrOptions(set(PAINTINGS))],
        "source_share": [RealInterval(0, 1, closed="both")],  # True is no share
        "still_threshold": [RealInterval(0, 255, closed="both"), None],
        "still_out_of": [StrOptions({"fit", "vocabularies"})],
        "n_neighbors": [IntInterval(1, MAX_NEIGHBORS, closed="both")],
    }

    # random_state=True loaded from files fitted before bools were refused
    _spacp_constraints_before = {"random_state": ["random_state"]}

    # the fitted state in a model file (docs/model-format.md): spacp's own stages only
    # parameters added after model format 1's first files, with the value those files
    # predict with (persistence fills them in when a file does not hold them)
    _spacp_params_before = {"dither": False, "n_vocabularies": 1, "painting": "translation",
                            "source_share": 0.0, "still_threshold": None,
                            "still_out_of": "fit", "n_neighbors": 1}

    _spacp_state = {
        "segmenter_": Nested(("SuperpixelSegmenter",)),
        "descriptor_": Nested(("SuperpixelDescriptor",)),
        "vocabulary_source_": Nested(("HierarchicalVocabulary",)),
        "vocabulary_target_": Nested(("HierarchicalVocabulary",)),
        "dictionary_": Nested(("TranslationDictionary",)),
        # members 2..n_vocabularies (spacp 0.2, issue 23); files before them have none
        "extra_vocabularies_source_": NestedList(("HierarchicalVocabulary",),
                                                MAX_VOCABULARIES - 1, before=list),
        "extra_vocabularies_target_": NestedList(("HierarchicalVocabulary",),
                                                MAX_VOCABULARIES - 1, before=list),
        "extra_dictionaries_": NestedList(("TranslationDictionary",), MAX_VOCABULARIES - 1,
                                          before=list),
        # every member's aligned patches (spacp 0.2, painting="aligned"); files before them
        # have none (None and []), and refuse painting="aligned"
        "aligned_patches_": Array("float32", ("n_aligned_words", "aligned_patch_size",
                                              "aligned_patch_size", 3), optional=True,
                                  before=lambda: None),
        "extra_aligned_patches_": ArrayList("float32", ("n_words", "patch_size", "patch_size", 3),
                                            MAX_VOCABULARIES - 1, before=list),
        # the training pairs left out as still (spacp 0.2, still_threshold); files before
        # it left none out
        "still_pairs_": Array("int64", ("n_still_pairs",), 0,
                              before=lambda: np.zeros(0, np.int64)),
        "_patch_cache": Transient(),
    }

    def _spacp_check_state(self):
        """For a loaded model file: the stages fit together, in every member."""
        members = self._members(hint=False)  # as many as n_vocabularies says
        desc = self.descriptor_  # its columns, counted as get_feature_names_out lists them
        n = 3 * (desc.color_bins or 0) + (128 if desc.texture is not None else 0) + \
            (1 if desc.include_y else 0)
        for k, (src, dst, d) in enumerate(members):
            names = (("vocabulary_source_", "vocabulary_target_", "dictionary_") if k == 0 else
                     tuple(f"{e}[{k - 1}]" for e in _EXTRAS))
            for name, voc in zip(names, (src, dst)):
                if not hasattr(voc, "node_centers_") or getattr(voc, "word_patches_", None) is None:
                    raise ValueError(f"{name} is not fitted with word patches")
            if getattr(d, "n_source_words_", None) is None:
                raise ValueError(f"{names[2]} is not fitted")
            if (d.n_source_words_, d.n_target_words_) != (src.n_words_, dst.n_words_):
                raise ValueError(f"{names[2]} translates {d.n_source_words_} into "
                                 f"{d.n_target_words_} words; the vocabularies have "
                                 f"{src.n_words_} and {dst.n_words_}")
            which = "" if k == 0 else f" ({names[0]} and {names[1]})"
            first = members[0][0].word_patches_.shape[1:]
            for name, voc in zip(names, (src, dst)):  # as fit makes them: one patch size
                if voc.word_patches_.shape[1:] != first:
                    raise ValueError(f"{name}'s word patches are {voc.word_patches_.shape[1:]}"
                                     f"; vocabulary_source_'s are {first}: every vocabulary "
                                     "of a predictor has one patch size")
            if src.n_features_in_ != dst.n_features_in_:
                raise ValueError(f"the two vocabularies{which} have descriptors of different "
                                 "dimensions")
            if n != src.n_features_in_:
                raise ValueError(f"descriptor_ describes a superpixel with {n} numbers; the "
                                 f"vocabularies{which} were built from {src.n_features_in_}")
        self._aligned_tables(members, finite=True)
        self._check_still_pairs()

    def _check_still_pairs(self):
        """``still_pairs_`` as ``fit`` writes it (load refuses, and save, anything else):
        increasing indices, each once, from 1 on (the first pair is never still)."""
        still = np.asarray(getattr(self, "still_pairs_", ()))
        if still.ndim != 1 or still.dtype.kind not in "iu":
            return  # not an index array: the schema refuses it by its dtype or shape
        if len(still) and (still[0] < 1 or np.any(still[1:] <= still[:-1])):
            raise ValueError("still_pairs_ must be increasing training-pair indices from 1 "
                             f"on, each once; got {still[:8].tolist()}"
                             f"{' ...' if len(still) > 8 else ''}")

    def _aligned_tables(self, members, finite=False):
        """Every member's aligned patches (a list), or None when the predictor holds none;
        refuses tables that do not fit the members (one a member, a row a source word, of
        the source vocabulary's patch size; with ``finite``, also NaN and inf)."""
        first = getattr(self, "aligned_patches_", None)
        extra = getattr(self, "extra_aligned_patches_", [])
        if not isinstance(extra, list):
            raise ValueError(f"extra_aligned_patches_ must be a list of arrays, got a "
                             f"{type(extra).__name__}")
        if first is None:
            if len(extra):
                raise ValueError(f"extra_aligned_patches_ holds {len(extra)} tables but "
                                 "aligned_patches_ is None")
            return None
        if len(extra) != len(members) - 1:
            raise ValueError(f"extra_aligned_patches_ holds {len(extra)} tables; n_vocabularies="
                             f"{len(members)} needs {len(members) - 1}")
        tables = [first, *extra]
        for k, (table, (src, _, _)) in enumerate(zip(tables, members)):
            name = "aligned_patches_" if k == 0 else f"extra_aligned_patches_[{k - 1}]"
            voc = "vocabulary_source_" if k == 0 else f"extra_vocabularies_source_[{k - 1}]"
            shape = np.shape(table)
            size = getattr(src, "patch_size", shape[1] if len(shape) > 1 else None)
            want = (getattr(src, "n_words_", shape[0] if shape else None), size, size, 3)
            if not isinstance(table, np.ndarray) or table.dtype != np.float32 or shape != want:
                raise ValueError(f"{name} must be a float32 array of shape {want} (an aligned "
                                 f"patch a word of {voc}), got {getattr(table, 'dtype', '')} "
                                 f"{type(table).__name__} of shape {shape}")
            if finite and not patches_in_unit_range(table):
                raise ValueError(f"{name} holds NaN, inf or values outside [0, 1] (an aligned "
                                 "patch is a mean of pixels in [0, 1])")
        return tables

    def __init__(self, segmenter=None, descriptor=None, vocabulary=None, dictionary=None,
                 memory=None, n_jobs=None, verbose=0, random_state=None, dither=True,
                 n_vocabularies=1, painting="translation", source_share=0.0,
                 still_threshold=None, still_out_of="fit", n_neighbors=1):
        self.segmenter = segmenter
        self.descriptor = descriptor
        self.vocabulary = vocabulary
        self.dictionary = dictionary
        self.memory = memory
        self.n_jobs = n_jobs
        self.verbose = verbose
        self.random_state = random_state
        self.dither = dither
        self.n_vocabularies = n_vocabularies
        self.painting = painting
        self.source_share = source_share
        self.still_threshold = still_threshold
        self.still_out_of = still_out_of
        self.n_neighbors = n_neighbors

    # ----------------------------------------------------- nested parameters of None stages
    def _stage(self, name):
        value = getattr(self, name)
        return _DEFAULTS[name]() if value is None else value

    def get_params(self, deep=True):
        """Parameters of the predictor and, with ``deep``, of its stages (defaults for None).

        Parameters
        ----------
        deep : bool, default=True

        Returns
        -------
        dict

        Examples
        --------
        >>> from spacp import AppearanceChangePredictor
        >>> params = AppearanceChangePredictor().get_params()
        >>> params["segmenter__n_segments"], params["vocabulary__n_words"], params["dictionary__mass"]
        (1000, 10000, 1.0)
        """
        params = super().get_params(deep=False)
        if deep:
            for name in _DEFAULTS:
                stage = self._stage(name)
                if hasattr(stage, "get_params") and not isinstance(stage, type):
                    for key, value in stage.get_params(deep=True).items():
                        params[f"{name}__{key}"] = value
        return params

    def set_params(self, **params):
        """Set parameters; nested ones of a None stage first make it its default instance.

        Parameters
        ----------
        **params : dict

        Returns
        -------
        self

        Examples
        --------
        >>> from spacp import AppearanceChangePredictor
        >>> acp = AppearanceChangePredictor().set_params(segmenter__n_segments=2500)
        >>> acp.segmenter.n_segments
        2500
        """
        params = dict(params)
        for name in _DEFAULTS:
            nested = any(k.startswith(name + "__") for k in params)
            if not nested:
                continue
            if name in params and params[name] is None:
                params[name] = _DEFAULTS[name]()  # None and a nested key: the default, set
            elif name not in params and getattr(self, name) is None:
                setattr(self, name, _DEFAULTS[name]())
        return super().set_params(**params)

    # ------------------------------------------------------------------------- helpers
    def _map_images(self, images, per_image, per_frame, extra, what):
        """``per_image(segmenter, descriptor, memory, *extra, image)`` for every image,
        through joblib; a lazy sequence of files or rendered frames goes to the workers
        as it is (``per_frame(..., sequence, index)``: they load the frames themselves)."""
        args = (self.segmenter_, self.descriptor_, as_memory(self.memory)) + tuple(extra)
        parallel = self.n_jobs not in (None, 1) and len(images) > 1
        if parallel and getattr(images, "loads_cheaply_elsewhere", False):
            function = per_frame
            tasks = (args + (images, i) for i in range(len(images)))
        else:
            function = per_image
            tasks = (args + (im,) for im in images)
        with Progress(len(images), what, enabled=self.verbose > 0 and what is not None) as bar:
            return parallel_map(function, tasks, self.n_jobs, progress=bar)

    def _describe(self, images, what):
        return self._map_images(images, _features, _features_of_frame, (), what)

    def _mass(self):
        return self._stage("dictionary").mass

    def _painted_mass(self):
        """The translation mass the painting reads (a float, or "wta"; a numpy scalar or
        an int read as the float it means), checked under every painting: None for the
        aligned painting, which reads none."""
        mass = self.dictionary_.effective_mass(self._mass())
        return None if self.painting == "aligned" else mass

    def _painting_record(self):
        """What a record keeps of the prediction-time parameters (the predictions folder's
        manifest, ``spacp evaluate``'s JSON): the painting, the mass it reads, the source
        share and the soft assignment's count, as the Python numbers they mean (-0.0 as
        0.0)."""
        return {"painting": str(self.painting), "mass": self._painted_mass(),
                "source_share": float(self.source_share) + 0.0,
                "n_neighbors": int(self.n_neighbors)}

    def _validate_stages(self):
        """Every stage's parameters checked (each stage's own constraints), before any
        work: ``fit`` calls the segmenter and the descriptor image by image, past their
        ``transform``'s checks, and fits the vocabularies and the dictionary only after
        every training image is described (``segmenter__n_segments=-1`` failed on a NaN,
        ``dictionary__mass=2`` after the whole description)."""
        for name in _DEFAULTS:
            stage = self._stage(name)
            if (not isinstance(stage, type) and hasattr(stage, "_validate_params")
                    and hasattr(stage, "_parameter_constraints")):  # a stage of your own
                stage._validate_params()

    def _members(self, hint=True):
        """``(source vocabulary, target vocabulary, dictionary)`` of every member, the
        first one's the ``vocabulary_source_``, ``vocabulary_target_`` and ``dictionary_``.
        Refuses fitted members that are not ``n_vocabularies`` (``set_params`` after
        ``fit``, lists set by hand: they would be averaged regardless, and saved into a
        file that cannot be loaded; ``hint``: the message says how to mend it)."""
        validate_parameter_constraints(
            {"n_vocabularies": self._parameter_constraints["n_vocabularies"]},
            {"n_vocabularies": self.n_vocabularies}, type(self).__name__)
        lengths = [len(getattr(self, name)) for name in _EXTRAS]
        for name, n in zip(_EXTRAS, lengths):
            if n != self.n_vocabularies - 1:
                how = (f" (fitted with {n + 1}: fit again, or set n_vocabularies back to "
                       f"{n + 1})" if hint and len(set(lengths)) == 1 else "")
                raise ValueError(f"{name} holds {n} members; n_vocabularies="
                                 f"{self.n_vocabularies} needs {self.n_vocabularies - 1}{how}")
        return [(self.vocabulary_source_, self.vocabulary_target_, self.dictionary_)] + list(
            zip(self.extra_vocabularies_source_, self.extra_vocabularies_target_,
                self.extra_dictionaries_))

    def _kept(self, name, key, inputs, make):
        """``make()``, kept under ``name`` for the same ``key`` and the very same ``inputs``
        (compared by identity: the entry holds them, so no object made since, a dictionary
        fitted again or an array replaced, can pass for them, as an ``id`` reused could)."""
        cache = self.__dict__.setdefault("_patch_cache", {})
        hit = cache.get(name)
        if hit is None or hit[0] != key or len(hit[1]) != len(inputs) or any(
                a is not b for a, b in zip(hit[1], inputs)):
            hit = (key, list(inputs), make())
            cache[name] = hit
        return hit[2]

    def _mixed_patches(self, mass, name="translation"):
        """Every member's mixed target patch of every source word under ``mass`` (made
        once for the same mass, translation matrices and target patches; ``name`` the
        entry it is kept under, so that two masses in use are kept side by side)."""
        inputs = [(dictionary.translation_matrix(mass), target.word_patches_)
                  for _, target, dictionary in self._members()]

        def make():
            tables = []
            for T, patches in inputs:
                flat = patches.reshape(len(patches), -1).astype(np.float64)
                tables.append(np.asarray(T @ flat, dtype=np.float32).reshape(
                    (T.shape[0],) + patches.shape[1:]))
            return tables

        return self._kept(name, mass, [x for pair in inputs for x in pair], make)

    def _calibrated_patches(self, mass, mixed, aligned):
        """``painting="calibrated"``: every member's aligned patches times the ratio of its
        mixed patches under ``mass`` to its mixed patches under mass 1.0, pixel by pixel
        and channel by channel (both plus ``_CALIBRATION_EPS``), clipped to [0, 1]; made
        once for the same inputs."""
        # at mass 1.0 the mix is the full mix: not made twice
        full = mixed if mass == 1.0 else self._mixed_patches(1.0, name="full translation")

        def make():
            eps = _CALIBRATION_EPS
            # the ratio first: at mass 1.0 it is exactly 1 and the aligned patches pass
            # bit for bit (a * (m + eps) / (f + eps), left to right, rounds a * (m + eps)
            # and is an ulp off a, which a float or uint16 prediction shows)
            return [np.clip(a * ((m + eps) / (f + eps)), 0, 1).astype(np.float32, copy=False)
                    for m, f, a in zip(mixed, full, aligned)]

        return self._kept("calibrated", mass, list(mixed) + list(full) + list(aligned), make)

    def _spacp_check_save(self):
        """Before a model file is written: what loading it would refuse, refused now."""
        if hasattr(self, "dictionary_"):
            self._aligned_tables(self._members(), finite=True)
            self._check_still_pairs()

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_patch_cache", None)
        return state

    def __setstate__(self, state):
        # a pickle written before a parameter existed (spacp 0.2.0's pickles predate
        # ``dither``): the value that gives its behaviour, as the model format does
        state = {**state, **params_before(type(self), state)}
        if "dictionary_" in state:  # fitted before the members existed: it has one
            for name in _EXTRAS:
                state.setdefault(name, [])
            # fitted before the aligned patches existed: it has none
            state.setdefault("aligned_patches_", None)
            state.setdefault("extra_aligned_patches_", [])
            # fitted before still_threshold existed: no pair was left out
            state.setdefault("still_pairs_", np.zeros(0, np.int64))
        super().__setstate__(state)

    # ----------------------------------------------------------------------------- fit
    @_fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y):
        """Learn vocabularies and dictionary from pixel-aligned image pairs.

        Parameters
        ----------
        X : list of images (or ImageSequence, or (n, H, W, 3) array)
            Source-condition images.
        y : list of images
            The same places under the target condition, pixel-aligned with ``X``: the same
            number of images, pair ``i`` of the same size.

        Returns
        -------
        self

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> rng = np.random.default_rng(0)
        >>> X = [rng.random((24, 32, 3)) for _ in range(2)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=12, vocabulary__n_words=4)
        >>> acp.fit(X, [1 - x for x in X]).vocabulary_target_.n_words_ <= 4
        True
        """
        self._validate_stages()
        src, single = check_images(X, "X")
        dst, _ = check_images(y, "y")
        if single:
            raise ValueError("X is a single image; fit needs a list of images")
        _check_aligned(src, dst, "pairs must match")
        for name, images in (("X", src), ("y", dst)):
            _check_segment_count(self._stage("segmenter"), images, name)
        src, dst, still, skip = self._moving_pairs(src, dst)
        self.segmenter_ = clone(self._stage("segmenter"))
        self.descriptor_ = clone(self._stage("descriptor"))
        vocabulary = self._stage("vocabulary")
        seeds = self._member_seeds(vocabulary)
        members = []
        for k in range(self.n_vocabularies):
            pair = [clone(vocabulary), clone(vocabulary)]
            for i, voc in enumerate(pair):
                # lent only where they are parameters of the stage (one of your own may
                # take neither)
                lent = _run_params(voc)
                if "n_jobs" in lent and lent["n_jobs"] is None:  # build and quantise on our cores
                    voc.set_params(n_jobs=self.n_jobs)
                if self.verbose > 0 and "verbose" in lent:  # progress of the k-means levels and
                    voc.set_params(verbose=self.verbose)  # the word patches
                if seeds is not None and seeds[2 * k + i] is not None:
                    if "random_state" not in voc.get_params(deep=False):
                        raise ValueError(f"vocabulary {type(voc).__name__} takes no "
                                         "random_state: the predictor seeds every "
                                         "member's two vocabularies through it")
                    voc.set_params(random_state=int(seeds[2 * k + i]))
            members.append((pair[0], pair[1], clone(self._stage("dictionary"))))
        if _streams(members[0][0], members[0][2]):
            dictionaries, aligned = fit_streaming(self, src, dst, members, self._chunk(), skip)
        else:
            dictionaries, aligned = self._fit_in_memory(src, dst, members, skip)
        _restore_run_params(members, dictionaries, vocabulary, self._stage("dictionary"))
        (self.vocabulary_source_, self.vocabulary_target_, _), *extra = members
        self.dictionary_ = dictionaries[0]
        self.extra_vocabularies_source_ = [m[0] for m in extra]
        self.extra_vocabularies_target_ = [m[1] for m in extra]
        self.extra_dictionaries_ = dictionaries[1:]
        tables = None if aligned is None else [
            _aligned_patches(sums, getattr(d, "source_fallback_", None))
            for sums, d in zip(aligned, dictionaries)]
        self.aligned_patches_ = None if tables is None else tables[0]
        self.extra_aligned_patches_ = [] if tables is None else tables[1:]
        self.still_pairs_ = still
        self.__dict__.pop("_patch_cache", None)
        return self

    def _moving_pairs(self, src, dst):
        """The training pairs ``fit`` learns from (``still_threshold``: the still ones left
        out), the indices of the still ones, and the set of those the vocabularies' k-means
        leaves out of the pairs it learns from (``still_out_of="vocabularies"``; else
        empty)."""
        none = np.zeros(0, np.int64)
        if self.still_threshold is None:
            return src, dst, none, frozenset()
        # spacp.datasets.still_frames of both conditions (the images are checked already)
        threshold = float(self.still_threshold)
        still = (still_flags((to_uint8(im) for im in src), threshold)
                 | still_flags((to_uint8(im) for im in dst), threshold))
        if not still.any():
            return src, dst, none, frozenset()
        keep = np.flatnonzero(~still)
        indices = np.flatnonzero(still).astype(np.int64)
        counted = self.still_out_of == "vocabularies"
        if self.verbose > 0:
            what = ("the vocabularies learn from" if counted else "fitting on")
            print(f"{type(self).__name__}: {int(still.sum())} of {len(still)} training pairs "
                  f"are still (still_threshold={self.still_threshold:g}); {what} "
                  f"{len(keep)}", file=sys.stderr, flush=True)
        if counted:
            return src, dst, indices, frozenset(indices.tolist())
        return select_images(src, keep), select_images(dst, keep), indices, frozenset()

    def _member_seeds(self, vocabulary):
        """The seeds of the members' vocabularies, source and target in turn (None, or a
        seed None: the vocabulary keeps its own ``random_state``). ``random_state`` draws
        them; without it, the first member keeps the vocabulary's seed (it is the model
        ``n_vocabularies=1`` fits) and the others are drawn apart from that seed (clones
        of one seed would be one model ``n_vocabularies`` times)."""
        n = 2 * self.n_vocabularies
        if self.random_state is not None:
            # the first two are what a single member draws: member 1 is that model
            return check_random_state(self.random_state).randint(0, 2**31 - 1, size=n)
        own = getattr(vocabulary, "random_state", None)
        if self.n_vocabularies == 1 or own is None:
            return None
        if isinstance(own, np.random.RandomState):  # drawn from a copy: the caller's stays
            own = copy.deepcopy(own)
        # the first member keeps the vocabulary's seed (None): it is the single model
        return [None, None] + list(check_random_state(own).randint(0, 2**31 - 1, size=n)[2:])

    def _fit_in_memory(self, src, dst, members, skip=frozenset()):
        """The stages' own ``fit`` on every image's features, all held in memory (for a
        vocabulary or a dictionary of another kind than spacp's); returns every member's
        fitted dictionary, and every member's aligned patch sums (None for vocabularies
        whose words or patch size they cannot be made from). ``skip``: the pairs the
        vocabularies are not fitted on (they are given words and counted all the same: a
        spacp vocabulary's word counts and word patches are made again from every pair's
        words, as the streamed fit makes them; a vocabulary of another kind keeps its own,
        of the pairs it is fitted on)."""
        f_src = self._describe(src, "describe source")
        f_dst = self._describe(dst, "describe target")
        fitted, words = [], []
        for voc_source, voc_target, dictionary in members:
            if skip:  # fitted on the other pairs, then every pair's words
                maps_src = voc_source.fit([f for i, f in enumerate(f_src) if i not in skip]
                                          ).transform(f_src)
                maps_dst = voc_target.fit([f for i, f in enumerate(f_dst) if i not in skip]
                                          ).transform(f_dst)
                _count_every_pair(voc_source, maps_src)
                _count_every_pair(voc_target, maps_dst)
            else:  # the words of the training superpixels come back from the fit
                maps_src = voc_source.fit_transform(f_src)
                maps_dst = voc_target.fit_transform(f_dst)
            # count the pairs with our workers
            if _run_params(dictionary).get("n_jobs", 0) is None:
                dictionary.set_params(n_jobs=self.n_jobs)
            fitted.append(dictionary.fit(
                maps_src, maps_dst,
                source_centers=voc_source.cluster_centers_,
                target_centers=voc_target.cluster_centers_,
            ))
            words.append([np.asarray(m.words) if isinstance(m, WordMap) else None
                          for m in maps_src])
        size = getattr(members[0][0], "patch_size", None)
        n_words = [getattr(m[0], "n_words_", None) for m in members]
        if not isinstance(size, numbers.Integral) or \
                not all(isinstance(n, numbers.Integral) for n in n_words) or \
                any(w is None for per in words for w in per):
            return fitted, None
        # the target images under the source superpixels, by every member's source words,
        # in chunks of pairs through joblib (as the streamed fit's pass 2 sums them)
        sums = [_PatchSums(n, size) for n in n_words]
        chunks = [(size, n_words, [(f_src[i].segmentation, f_dst[i].segmentation.image,
                                    [per[i] for per in words])
                                   for i in range(c, min(c + 32, len(f_src)))])
                  for c in range(0, len(f_src), 32)]
        for part in parallel_map(_aligned_sums, chunks, self.n_jobs):
            for m, per in enumerate(part):
                for pair_sums in per:
                    sums[m].add(*pair_sums)
        return fitted, sums

    def _chunk(self):
        """Images a chunk of the per-image work holds (fit's passes, predict)."""
        return max(8, 16 * effective_n_jobs(self.n_jobs))

    # ------------------------------------------------------------------------- predict
    def _render(self, X, vocabularies, tables):
        """Every image painted from ``tables[k][its words in vocabularies[k]]``, averaged
        over the members ``k``, in chunks of images: each chunk runs start to end in the
        workers (superpixels, descriptors, words, painting), so that only the predictions
        come back and are kept."""
        # read here, not only in fit: set_params(dither=...) after fit is honoured, and
        # checked ("no" would be truthy, None falsy: silently the other way)
        # (n_jobs and verbose too: joblib's and the progress bar's errors named neither)
        read = ("dither", "n_jobs", "verbose")
        validate_parameter_constraints({k: self._parameter_constraints[k] for k in read},
                                       {k: getattr(self, k) for k in read},
                                       type(self).__name__)
        # what the workers need of them; each worker quantises with the vocabulary stage's
        # own n_jobs (None: one thread), whatever a fitted vocabulary carries (a model file
        # written before fit gave them back their stages' carries the fit's)
        stage = self._stage("vocabulary")
        lent = _run_params(stage)  # a stage of your own may take no n_jobs
        if "n_jobs" in lent and "n_jobs" in getattr(stage, "_parameter_constraints", {}):
            validate_parameter_constraints(
                {"n_jobs": stage._parameter_constraints["n_jobs"]},
                {"n_jobs": lent["n_jobs"]}, type(stage).__name__)
        images, single = check_images(X, "X")
        _check_segment_count(self.segmenter_, images, "X")
        chunk = self._chunk()
        trees = [quantiser(v, stage) for v in vocabularies]
        n_neighbors = self._checked_neighbors(trees)
        out = []
        with Progress(len(images), "predict", enabled=self.verbose > 0) as bar:
            for c in range(0, len(images), chunk):
                out += self._map_images(images[c:c + chunk], _render_image, _render_frame,
                                        (trees, tables, bool(self.dither), n_neighbors),
                                        None)
                bar.update(min(chunk, len(images) - c))
        return out[0] if single else out

    def _checked_neighbors(self, vocabularies):
        """``n_neighbors`` (read at prediction time, as ``dither``), checked against the
        vocabularies it searches: each needs ``kneighbors`` (one with fewer words mixes
        them all, :func:`_render_image`)."""
        validate_parameter_constraints(
            {"n_neighbors": self._parameter_constraints["n_neighbors"]},
            {"n_neighbors": self.n_neighbors}, type(self).__name__)
        k = int(self.n_neighbors)
        if k == 1:
            return k
        for i, v in enumerate(vocabularies):
            which = "the first member's vocabulary" if i == 0 else f"member {i + 1}'s vocabulary"
            if not callable(getattr(v, "kneighbors", None)):
                raise ValueError(f"n_neighbors={k} searches every superpixel's nearest words, "
                                 f"but {which} ({type(v).__name__}) has no kneighbors method; "
                                 "use n_neighbors=1")
        return k

    def predict(self, X):
        """The images predicted under the target condition.

        Every superpixel is painted as ``painting`` says (read now, as ``dither`` and
        ``dictionary.mass`` are): the mixed target word patches of its source word
        ("translation", the paper's), its source word's aligned patch ("aligned"), or
        that patch times the ratio of the mix under the mass to the mix under mass 1.0
        ("calibrated").
        The tables painted from are made once and kept until a fitted part is replaced or
        fitted again: an array written into in place (``word_patches_[w] = ...``) is not
        seen; assign a new array instead. Aligned patches holding NaN or inf are refused,
        checked once an array: written into in place after a prediction they are not
        checked again (the aligned painting at ``source_share=0``, which paints the
        aligned patches themselves, paints them).

        Parameters
        ----------
        X : image or list of images
            Source-condition images (uint8, uint16 or float in [0, 1], grey or RGB).

        Returns
        -------
        ndarray or list of ndarray
            Each the size and dtype of its input (grey inputs give grey predictions).

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> rng = np.random.default_rng(0)
        >>> X = [(rng.random((24, 32, 3)) * 255).astype(np.uint8) for _ in range(2)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=12, vocabulary__n_words=4).fit(X, X)
        >>> acp.predict(X[0]).dtype
        dtype('uint8')
        """
        members, tables = self._painting_tables()
        return self._render(X, [m[0] for m in members], tables)

    def _painting_tables(self):
        """The members and the patch table every member paints, as ``painting`` says
        (read now): what :meth:`predict` paints, and what it would refuse, refused before
        any image is read (``spacp predict`` calls it before it makes its folder)."""
        check_is_fitted(self, "dictionary_")
        # read here, not only in fit: set_params(painting=...) after fit is honoured, and
        # checked
        validate_parameter_constraints(
            {k: self._parameter_constraints[k] for k in ("painting", "source_share")},
            {"painting": self.painting, "source_share": self.source_share},
            type(self).__name__)
        members = self._members()
        # n_neighbors too (a bad count, a vocabulary without kneighbors): refused before a
        # predictions folder is made or its manifest written
        self._checked_neighbors([m[0] for m in members])
        aligned = None
        if self.painting in ("aligned", "calibrated"):
            aligned = self._aligned_tables(members)
            if aligned is None:
                raise ValueError(_NO_ALIGNED.format(
                    painting=self.painting,
                    why="a model fitted, or a model file written, before spacp computed them, "
                        "or a predictor made by inverse(), or fitted with a vocabulary that "
                        "gives no WordMaps or no patch_size"))
            # NaN or inf set by hand: refused, checked once a table
            self._kept("finite aligned", None, aligned,
                       lambda: self._aligned_tables(members, finite=True))
        # checked under every painting (the aligned one reads none), as save checks it: a
        # mass that no model file would hold is not painted with
        mass = self._painted_mass()
        if self.painting == "aligned":  # no target vocabulary, no mass
            tables = aligned
        else:
            tables = self._mixed_patches(mass)
            if self.painting == "calibrated":
                tables = self._calibrated_patches(mass, tables, aligned)
        return members, self._shared_tables(tables, members)

    def _shared_tables(self, tables, members):
        """``tables`` with ``source_share`` of the members' own source word patches mixed
        in (made once for the same share and the same arrays: a robot predicting one frame
        at a time does not mix every table again for every frame)."""
        share = float(self.source_share)
        if share == 0:
            return tables
        own = [getattr(m[0], "word_patches_", None) for m in members]
        return self._kept("source_share", share, list(tables) + own,
                          lambda: _with_source_share(tables, members, share))

    def transform(self, X):
        """The same as :meth:`predict`, so that the predictor chains in a Pipeline.

        Parameters
        ----------
        X : image or list of images

        Returns
        -------
        ndarray or list of ndarray

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> grey = [np.full((20, 30), v, np.uint8) for v in (40, 200)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=4, descriptor__texture=None, vocabulary__n_words=2)
        >>> acp.fit(grey, grey[::-1]).transform(grey[1]).shape   # grey in, grey out
        (20, 30)
        """
        return self.predict(X)

    def word_images(self, X, condition="source"):
        """Images rendered from their own words (the paper's Fig. 9 "word images").

        Parameters
        ----------
        X : image or list of images
        condition : {"source", "target"}, default="source"
            Which vocabulary describes the images (they must be of that condition).

        Returns
        -------
        ndarray or list of ndarray

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> X = [np.full((20, 30, 3), v, np.uint8) for v in (40, 200)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=6, descriptor__include_y=False, vocabulary__n_words=2,
        ...     vocabulary__depth=1).fit(X, X[::-1])
        >>> int(acp.word_images(X[0], condition="target").mean()) < 100
        True
        """
        check_is_fitted(self, "dictionary_")
        if condition not in ("source", "target"):
            raise ValueError(f"condition must be 'source' or 'target', got {condition!r}")
        vocs = [m[0] if condition == "source" else m[1] for m in self._members()]
        return self._render(X, vocs, [v.word_patches_ for v in vocs])

    def inverse(self):
        """A fitted predictor of the other direction, sharing the fitted vocabularies.

        It paints ``painting="translation"`` only, whatever this predictor's painting: the
        other direction's aligned patches (the source images under the target
        superpixels), which ``"aligned"`` and ``"calibrated"`` paint from, are not summed by
        ``fit``, so its ``aligned_patches_`` is None and its ``painting`` is
        ``"translation"`` (fit the other direction to paint it aligned).

        Returns
        -------
        AppearanceChangePredictor

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> X = [np.full((20, 30, 3), v, np.uint8) for v in (40, 200)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=6, descriptor__include_y=False, vocabulary__n_words=2,
        ...     vocabulary__depth=1).fit(X, X[::-1])
        >>> inv = acp.inverse()
        >>> inv.vocabulary_source_ is acp.vocabulary_target_
        True
        """
        check_is_fitted(self, "dictionary_")
        self._members()  # as many as n_vocabularies says
        inv = clone(self).set_params(painting="translation")
        inv.segmenter_, inv.descriptor_ = self.segmenter_, self.descriptor_
        inv.vocabulary_source_ = self.vocabulary_target_
        inv.vocabulary_target_ = self.vocabulary_source_
        inv.dictionary_ = self.dictionary_.inverse()
        inv.extra_vocabularies_source_ = list(self.extra_vocabularies_target_)
        inv.extra_vocabularies_target_ = list(self.extra_vocabularies_source_)
        inv.extra_dictionaries_ = [d.inverse() for d in self.extra_dictionaries_]
        # the other direction's aligned patches (the source images under the target
        # superpixels) were not summed: the inverse paints "translation" only
        inv.aligned_patches_, inv.extra_aligned_patches_ = None, []
        inv.still_pairs_ = self.still_pairs_.copy()  # a pair is still in either condition
        return inv

    def score(self, X, y):
        """Image similarity of the predictions to ``y``: 1 - mean absolute difference.

        Parameters
        ----------
        X : list of images (source condition)
        y : list of images (target condition, aligned)

        Returns
        -------
        float
            In [0, 1], higher is better (intensities scaled to [0, 1]).

        Examples
        --------
        >>> import numpy as np
        >>> from spacp import AppearanceChangePredictor
        >>> X = [np.full((20, 30, 3), v, np.uint8) for v in (40, 200)]
        >>> acp = AppearanceChangePredictor(random_state=0).set_params(
        ...     segmenter__n_segments=6, descriptor__include_y=False, vocabulary__n_words=2,
        ...     vocabulary__depth=1).fit(X, X)
        >>> acp.score(X, X) > 0.9
        True
        """
        check_is_fitted(self, "dictionary_")
        sources, _ = check_images(X, "X")
        targets, _ = check_images(y, "y")
        _check_aligned(sources, targets, "score compares the prediction of X[i] with y[i]")
        pred = self.predict(X)
        pred = [pred] if isinstance(pred, np.ndarray) else pred
        diffs = [np.abs(to_float_rgb(p) - to_float_rgb(t)).mean() for p, t in zip(pred, targets)]
        return float(1.0 - np.mean(diffs))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.target_tags.required = True
        return tags
