"""Still frames (spacp.datasets.still_frames) and the evaluation on the moving frames alone."""

import cv2
import numpy as np
import pytest

from spacp.datasets import AlignedDataset, ImageSequence, make_route, still_frames
from spacp.experiments import ExperimentRun, compare_ways, default_predictor, seqslam_matchers


def _slow_still(frames, threshold):
    """Reference: grey by the MATLAB weights, rounded; a 32x64 area thumbnail; the mean
    absolute difference to the frame before, pixel by pixel."""
    out, previous = [], None
    for f in frames:
        f = np.asarray(f, np.float64)
        grey = np.floor(f @ [0.298936021293775, 0.587043074451121, 0.114020904255103] + 0.5)
        thumb = cv2.resize(np.clip(grey, 0, 255).astype(np.uint8), (64, 32),
                           interpolation=cv2.INTER_AREA).astype(int)
        if previous is None:
            out.append(False)
        else:
            total = sum(abs(int(a) - int(b)) for a, b in zip(thumb.ravel(), previous.ravel()))
            out.append(total / thumb.size < threshold)
        previous = thumb
    return out


def _with_stop(route, at, length):
    """The route's frames with frame ``at`` repeated ``length`` times (a stop), a dataset."""
    index = np.r_[np.arange(at + 1), np.full(length, at), np.arange(at + 1, route.n_frames)]
    return AlignedDataset({c: ImageSequence.from_array(np.stack(route[c])[index])
                           for c in route.conditions}, name="route with a stop")


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=40, image_size=(48, 85), random_state=1)


def test_repeated_and_nearly_repeated_frames_are_still(route):
    frames = list(route["winter"][:6])
    rng = np.random.default_rng(0)
    noisy = np.clip(frames[2].astype(int) + rng.integers(-1, 2, frames[2].shape), 0, 255)
    sequence = frames[:3] + [frames[2].copy(), noisy.astype(np.uint8)] + frames[3:]
    mask = still_frames(sequence)
    assert mask.tolist() == [False, False, False, True, True, False, False, False]
    assert mask.tolist() == _slow_still(sequence, 2.0)
    assert not still_frames(sequence, threshold=0).any()  # strictly below the threshold
    assert still_frames(sequence, threshold=256).tolist() == [False] + [True] * 7


def test_matches_the_slow_reference_on_a_route_with_stops():
    route = make_route(n_frames=120, image_size=(48, 85), random_state=0)
    for t in (0.5, 2.0, 8.0):
        assert still_frames(route["spring"], t).tolist() == _slow_still(route["spring"], t)


def test_a_dataset_is_still_where_any_condition_is(route):
    summer = np.stack(route["spring"][:5])
    winter = np.stack(route["winter"][:5])
    winter[3] = winter[2]  # only the winter camera stands still at frame 3
    summer[1] = summer[0]  # only the summer one at frame 1
    data = AlignedDataset({"spring": ImageSequence.from_array(summer),
                           "winter": ImageSequence.from_array(winter)})
    assert still_frames(data).tolist() == [False, True, False, True, False]
    assert still_frames(data["winter"]).tolist() == [False, False, False, True, False]


def test_every_image_type_gives_the_same_frames_and_none_is_modified(route):
    frames = list(route["winter"][:4])
    frames.insert(2, frames[1].copy())
    expected = still_frames(frames)
    copies = [f.copy() for f in frames]
    as_float = [f / 255.0 for f in frames]
    as_uint16 = [f.astype(np.uint16) * 257 for f in frames]
    as_grey = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in frames]
    for variant in (as_float, as_uint16):
        assert still_frames(variant).tolist() == expected.tolist()
    assert still_frames(as_grey)[2]
    assert still_frames([g[:, :, None] for g in as_grey]).tolist() == still_frames(
        as_grey).tolist()  # (H, W, 1) as (H, W)
    assert all((a == b).all() for a, b in zip(frames, copies))


def test_bad_input_is_named(route):
    frames = list(route["winter"][:3])
    for bad in (-1, float("nan"), True, "2"):
        with pytest.raises(ValueError, match="threshold must be a number >= 0"):
            still_frames(frames, threshold=bad)
    for bad in ((32,), (0, 64), (32.0, 64), "32x64"):
        with pytest.raises(ValueError, match="size must be"):
            still_frames(frames, size=bad)
    with pytest.raises(ValueError, match="image 1 has 4 channels"):
        still_frames([frames[0], np.zeros((48, 85, 4), np.uint8)])
    data = AlignedDataset({"a": ImageSequence.from_array(np.stack(frames)),
                           "b": ImageSequence(lambda k: np.full((48, 85, 3), 2.0),
                                              ["x", "y", "z"], (48, 85, 3))})
    with pytest.raises(ValueError, match=r"image 0 \(condition 'b'\) is float"):
        still_frames(data)


def test_the_stops_of_the_real_frames(nordland_small):
    mask = still_frames(nordland_small)
    # the long station stop of the first half: frames 111 to 161 show one place
    assert mask[112:162].all() and not mask[111] and not mask[162]
    assert not mask[250:320].any()  # a stretch of open line
    h = nordland_small.n_frames // 2
    assert (int(mask[:h].sum()), int(mask[h:].sum())) == (196, 66)


def test_moving_only_leaves_the_still_test_frames_out_of_every_sequence(route):
    data = _with_stop(route, 28, 6)  # test frames 20-45, the stop in them
    run = ExperimentRun(data, None, "winter", 20, 0, default_predictor(
        data.image_shape, 20).set_params(vocabulary__n_words=16), random_state=0)
    run.fit()
    predicted, words = run.predict(), run.word_images()
    still = run.still_test_frames()
    assert still.tolist() == still_frames(data.subset(run.test)).tolist()
    assert still[9:15].all() and still.sum() == 6
    rows, _ = run.ways(seqslam_matchers(4), predicted, words, moving_only=True)
    keep = np.flatnonzero(~still)
    by_hand, _ = compare_ways(seqslam_matchers(4), [run.queries[i] for i in keep],
                              [run.database[i] for i in keep],
                              [predicted[i] for i in keep], [words[i] for i in keep],
                              names=(run.source, run.target))
    assert [(r["translate"], r["input"], r["database"]) for r in rows] == [
        (r["translate"], r["input"], r["database"]) for r in by_hand]
    assert [r["max_f"] for r in rows] == pytest.approx([r["max_f"] for r in by_hand])
    assert {r["frames"] for r in rows} == {"moving"}
    every, _ = run.ways(seqslam_matchers(4), predicted, words)
    assert not any("frames" in r for r in every)


@pytest.mark.filterwarnings("ignore:ds=20 needs trajectories")  # 20 test frames
def test_the_demo_reports_the_moving_frames(tmp_path, route):
    from spacp.demo import run_demo

    data = _with_stop(route, 28, 6)
    res = run_demo(data, out=tmp_path, quiet=True)
    moving = res["moving_frames"]
    assert (moving["n_still"], moving["n_moving"]) == (6, 17)  # 23 test frames
    assert set(moving["ways"]) == {"database", "queries"}
    assert {r["frames"] for r in moving["rows"]} == {"moving"}
    assert "On the 17 moving test frames alone (6 still ones left out" in res["summary"]
    assert "| SeqSLAM, moving frames only | 10 |" in res["table"]
    still_free = run_demo(route, out=tmp_path / "b", quiet=True)
    assert still_free["moving_frames"] is None and "moving" not in still_free["table"]
