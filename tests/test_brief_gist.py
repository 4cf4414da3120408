import cv2
import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from spacp.place_recognition import BriefGist
from spacp.place_recognition.brief_gist import hamming_distances, opponent_channels


def _opencv_reference(image, size=60, n_bytes=32):
    small = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA).astype(int)
    r, g, b = small[..., 0], small[..., 1], small[..., 2]
    channels = [np.clip(np.rint(0.5 * (255 + g - r)), 0, 255),
                np.clip(np.rint(0.25 * (510 + r + g - 2 * b)), 0, 255),
                np.clip(np.rint((r + g + b) / 3), 0, 255)]
    brief = cv2.xfeatures2d.BriefDescriptorExtractor_create(n_bytes)
    out = []
    for ch in channels:
        _, d = brief.compute(ch.astype(np.uint8), [cv2.KeyPoint((size - 1) / 2, (size - 1) / 2, 7)])
        out.append(d[0])
    return np.concatenate(out)


def test_bits_identical_to_per_channel_opencv(small_route):
    frames = list(small_route["summer"][:5])
    feats = BriefGist().fit(frames).database_features_
    assert feats.shape == (5, 96) and feats.dtype == np.uint8
    for f, image in zip(feats, frames):
        np.testing.assert_array_equal(f, _opencv_reference(image))


def test_hamming_equals_unpackbits():
    rng = np.random.default_rng(0)
    A = rng.integers(0, 256, (7, 96), dtype=np.uint8)
    B = rng.integers(0, 256, (5, 96), dtype=np.uint8)
    ref = np.array([[np.unpackbits(a ^ b).sum() for b in B] for a in A])
    np.testing.assert_array_equal(hamming_distances(A, B), ref)
    np.testing.assert_array_equal(hamming_distances(A[:, :13], B[:, :13]),
                                  [[np.unpackbits(a ^ b).sum() for b in B[:, :13]] for a in A[:, :13]])


def test_similarity_tiles_grey_and_matching(small_route):
    db = list(small_route["winter"][:20])
    bg = BriefGist().fit(db)
    S = bg.decision_function(db)
    assert S.shape == (20, 20) and (np.diag(S) == 0).all() and (S <= 0).all()
    assert (bg.predict(db).index == np.arange(20)).all()
    assert BriefGist(n_tiles=2).fit(db).database_features_.shape == (20, 4 * 96)
    assert BriefGist(color="grey", bytes_per_channel=16).fit(db).database_features_.shape == (20, 16)
    assert opponent_channels(np.zeros((1, 1, 3), np.uint8))[0][0, 0] == 128


def test_parameters():
    with pytest.raises(InvalidParameterError):
        BriefGist(size=56).fit([np.zeros((60, 60, 3), np.uint8)])
    with pytest.raises(ValueError, match="16, 32 or 64"):
        BriefGist(bytes_per_channel=20).fit([np.zeros((60, 60, 3), np.uint8)])
