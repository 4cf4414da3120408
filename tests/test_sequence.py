"""``AlignedDataset`` built from what a user holds: ImageSequences, arrays or lists of
arrays; anything else refused naming the condition."""

import numpy as np
import pytest

import spacp
from spacp.datasets import AlignedDataset, ImageSequence, still_frames


def _frames(n, seed, shape=(8, 12, 3)):
    return [np.random.default_rng([seed, i]).integers(0, 256, shape, dtype=np.uint8)
            for i in range(n)]


def test_lists_and_arrays_of_frames_make_the_same_dataset_as_sequences():
    summer, winter = _frames(4, 0), _frames(4, 1)
    copies = [f.copy() for f in summer]
    built = AlignedDataset({"summer": summer, "winter": np.stack(winter)})
    wrapped = AlignedDataset({"summer": ImageSequence.from_array(np.stack(summer)),
                              "winter": ImageSequence.from_array(np.stack(winter))})
    assert built.conditions == ("summer", "winter") and built.n_frames == 4
    assert built.image_shape == (8, 12, 3)
    for c in built:
        assert isinstance(built[c], ImageSequence)
        for a, b in zip(built[c], wrapped[c]):
            np.testing.assert_array_equal(a, b)
    for a, b in zip(summer, copies):  # the caller's frames untouched, their list too
        np.testing.assert_array_equal(a, b)
    assert len(summer) == 4 and all(f.flags.writeable for f in summer)
    assert not built["summer"][0].flags.writeable  # the dataset's frames are read-only
    # what the user came for: the functions that take a dataset take it
    np.testing.assert_array_equal(still_frames(built), still_frames(wrapped))


@pytest.mark.parametrize("sequences, error, match", [
    ({"summer": [np.zeros((8, 12), np.uint8)]}, ValueError,
     r"condition 'summer': expected an ImageSequence, an \(n, H, W, 3\) uint8 array or a "
     r"list of \(H, W, 3\) uint8 arrays; frame 0: uint8 array of shape \(8, 12\)"),
    ({"summer": [np.zeros((8, 12, 3), np.uint8), np.zeros((9, 12, 3), np.uint8)]},
     ValueError, r"condition 'summer': frame 1 is 9x12, frame 0 8x12"),
    ({"summer": [np.zeros((8, 12, 3), np.uint8), "frame.png"]}, ValueError,
     r"condition 'summer': .*; frame 1: str"),
    ({"summer": np.zeros((2, 8, 12, 3))}, ValueError,
     r"condition 'summer': .*; got float64 array of shape \(2, 8, 12, 3\)"),
    ({"summer": "frames/"}, TypeError, r"condition 'summer': .*; got str"),
    ({"summer": []}, ValueError, r"condition 'summer' has no frames"),
    ({1: [np.zeros((8, 12, 3), np.uint8)]}, TypeError, r"condition names must be strings, "
                                                       r"got 1"),
    # a list is not a dict (a TypeError, as a condition's frames of another type are); an
    # empty dict is: the message does not say "got dict" of a dict
    ([np.zeros((8, 12, 3), np.uint8)], TypeError, r"needs a dict of condition names to "
                                                  r"frames, got list"),
    (None, TypeError, r"needs a dict of condition names to frames, got NoneType"),
    ({}, ValueError, r"needs at least one condition, got an empty dict$"),
])
def test_what_is_not_frames_is_refused_naming_the_condition(sequences, error, match):
    with pytest.raises(error, match=match):
        AlignedDataset(sequences)


def test_conditions_of_different_lengths_or_sizes_are_still_refused():
    with pytest.raises(ValueError, match=r"differ in their number of frames: "
                                         r"\{'a': 3, 'b': 2\}"):
        AlignedDataset({"a": _frames(3, 0), "b": _frames(2, 1)})
    with pytest.raises(ValueError, match="differ in their image size"):
        AlignedDataset({"a": _frames(2, 0), "b": _frames(2, 1, (8, 10, 3))})


def test_a_subset_of_one_index_is_a_dataset_of_that_frame():
    # before: the sequences' integer index gave frames, refused as "condition 'a': expected
    # an ImageSequence, ..." (an AttributeError before that), naming what the user never gave
    data = AlignedDataset({"a": _frames(4, 0), "b": np.stack(_frames(4, 1))}, places=[7, 8, 9, 10])
    for index in (2, np.int64(2), -2):
        one = data.subset(index)
        assert one.n_frames == 1 and one.places.tolist() == [9]
        np.testing.assert_array_equal(one["b"][0], data["b"][2])
    with pytest.raises(IndexError):
        data.subset(4)


def test_masked_arrays_are_refused_everywhere_they_enter():
    # numpy's conversions drop a mask silently (and the finiteness check then failed on a
    # float masked image with an IndexError from numpy): refused, naming what was masked
    rng = np.random.default_rng(0)
    frame = np.ma.masked_array(rng.integers(0, 256, (16, 24, 3), dtype=np.uint8), mask=False)
    frame.mask[0, 0, 0] = True
    stack = np.ma.stack([frame, frame])
    with pytest.raises(ValueError, match="condition 's': frame 1 is a masked array"):
        AlignedDataset({"s": [frame.data, frame], "w": [frame.data] * 2})
    with pytest.raises(ValueError, match="condition 's' is a masked array"):
        AlignedDataset({"s": stack, "w": stack.data})
    with pytest.raises(ValueError, match="frames is a masked array"):
        ImageSequence.from_array(stack)
    seg = spacp.SuperpixelSegmenter(n_segments=8)
    with pytest.raises(ValueError, match="image 0 is a masked array"):
        seg.fit_transform([frame])
    with pytest.raises(ValueError, match="X is a masked array"):
        seg.fit_transform(stack)
    with pytest.raises(ValueError, match="the image is a masked array"):
        seg.fit_transform(np.ma.masked_array(np.zeros((8, 8, 3)), mask=True))
    assert np.ma.is_masked(frame) and frame.mask[0, 0, 0]  # the caller's mask untouched
