import numpy as np
import pytest
from scipy import sparse

from spacp import TranslationDictionary
from spacp.dictionary import apply_mass
from spacp.segmentation import Segmentation
from spacp.vocabulary import WordMap


def _random_pair(rng, shape=(30, 40), n_sa=12, n_sb=9, n_a=7, n_b=5):
    la = np.sort(rng.integers(0, n_sa, shape), axis=1)
    lb = np.sort(rng.integers(0, n_sb, shape), axis=0)
    la = np.unique(la, return_inverse=True)[1].reshape(shape)
    lb = np.unique(lb, return_inverse=True)[1].reshape(shape)
    sa = Segmentation.from_labels(np.zeros(shape), la)
    sb = Segmentation.from_labels(np.zeros(shape), lb)
    return (WordMap(sa, rng.integers(0, n_a, sa.n_segments), n_a),
            WordMap(sb, rng.integers(0, n_b, sb.n_segments), n_b))


def test_counts_equal_pixel_loop():
    rng = np.random.default_rng(0)
    pairs = [_random_pair(rng) for _ in range(4)]
    d = TranslationDictionary().fit([p[0] for p in pairs], [p[1] for p in pairs])
    assert sparse.issparse(d.counts_)
    ref = np.zeros((7, 5), int)
    for a, b in pairs:
        wa, wb = a.image(), b.image()
        for y in range(wa.shape[0]):
            for x in range(wa.shape[1]):
                ref[wa[y, x], wb[y, x]] += 1
    np.testing.assert_array_equal(d.counts_.toarray(), ref)


def _slow_mass(row, mass):
    order = sorted(range(len(row)), key=lambda j: (-row[j], j))
    order = [j for j in order if row[j] > 0]
    kept, total = [], 0.0
    for j in order:
        if mass == "wta" and kept:
            break
        if mass != "wta" and total >= mass - 1e-12:
            break
        kept.append(j)
        total += row[j]
    out = np.zeros(len(row))
    for j in kept:
        out[j] = row[j]
    return out / out.sum() if out.sum() else out


@pytest.mark.parametrize("mass", ["wta", 0.25, 0.5, 0.75, 1.0])
def test_mass_rule_matches_slow_reference(mass):
    rng = np.random.default_rng(1)
    dense = rng.random((30, 12)) * (rng.random((30, 12)) < 0.4)
    dense[3] = 0  # an empty row stays empty
    dense[5, [2, 7]] = 0.5  # a tie
    probs = dense / np.maximum(dense.sum(1, keepdims=True), 1e-300)
    got = apply_mass(sparse.csr_matrix(probs), mass).toarray()
    ref = np.array([_slow_mass(r, mass) for r in probs])
    np.testing.assert_allclose(got, ref, atol=1e-12)
    nonempty = probs.sum(1) > 0
    np.testing.assert_allclose(got[nonempty].sum(1), 1.0)


def test_translate_inverse_and_parameter_mass():
    rng = np.random.default_rng(2)
    pairs = [_random_pair(rng) for _ in range(3)]
    d = TranslationDictionary(mass=0.5).fit([p[0] for p in pairs], [p[1] for p in pairs])
    counts = d.counts_.toarray().astype(float)
    full = d.translate(np.arange(7), mass=1.0).toarray()
    np.testing.assert_allclose(full, counts / counts.sum(1, keepdims=True))
    half = d.translate(np.arange(7)).toarray()  # the parameter's mass
    np.testing.assert_allclose(half, np.array([_slow_mass(r, 0.5) for r in full]))
    inv = d.inverse()
    np.testing.assert_array_equal(inv.counts_.toarray(), d.counts_.toarray().T)
    np.testing.assert_allclose(inv.translate(np.arange(5), mass=1.0).toarray(),
                               counts.T / counts.T.sum(1, keepdims=True))
    with pytest.raises(ValueError, match=r"\[0, 7\)"):
        d.translate([7])


def test_unseen_source_words_fall_back():
    shape = (4, 6)
    seg = Segmentation.from_labels(np.zeros(shape), np.repeat(np.arange(3), 2)[None, :].repeat(4, 0))
    src = WordMap(seg, np.array([0, 1, 0]), 4)  # words 2 and 3 never seen
    dst = WordMap(seg, np.array([1, 2, 0]), 3)
    centres = np.array([[0.0], [10.0], [9.0], [1.0]])  # 2 is near 1, 3 is near 0
    d = TranslationDictionary().fit([src], [dst], source_centers=centres)
    T = d.translate(np.arange(4)).toarray()
    np.testing.assert_allclose(T[2], T[1])
    np.testing.assert_allclose(T[3], T[0])
    assert d.source_fallback_.tolist() == [0, 1, 1, 0]
    # without centres: the overall target distribution
    d2 = TranslationDictionary().fit([src], [dst])
    prior = d2.counts_.toarray().sum(0) / d2.counts_.sum()
    np.testing.assert_allclose(d2.translate([3]).toarray()[0], prior)


def test_fit_errors():
    rng = np.random.default_rng(3)
    a, b = _random_pair(rng)
    with pytest.raises(ValueError, match="1 source word maps but 2 target"):
        TranslationDictionary().fit([a], [b, b])
    with pytest.raises(ValueError, match="empty"):
        TranslationDictionary().fit([], [])
    small = Segmentation.from_labels(np.zeros((5, 5)), np.zeros((5, 5), int))
    with pytest.raises(ValueError, match="pair 0"):
        TranslationDictionary().fit([a], [WordMap(small, np.array([0]), 5)])
    with pytest.raises(ValueError, match=r"target_word_maps\[1\] comes from a vocabulary of 6"):
        TranslationDictionary().fit([a, a], [b, WordMap(b.segmentation, b.words, 6)])
    with pytest.raises(ValueError, match="not a WordMap"):
        TranslationDictionary().fit([a], [np.zeros(3)])
