"""Frames between two key frames: tracked from both ends, held to the implied shape as far as the image earns."""

import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.levelset import sdf_from_mask
from pfseg.levelset.interpolation import interpolated_sdfs
from pfseg.smoothing.smoother import chains
from pfseg.tracking import TRACKERS, assess, planned_steps, track_frames
from pfseg.tracking.bridge import Prediction, bridges, calibrate

from ..helpers import dice, disk, moving_disk_sequence


def tracked(frames, keys, seed=0, bridged=True):
    config = load_config(overrides=["tracker.n_particles=8"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(seed))
    calls = []
    try:
        result = track_frames(tracker, frames, keys, progress=calls.append, bridged=bridged)
    finally:
        tracker.close()
    return result, tracker.history, len(calls)


@pytest.fixture(scope="module")
def clear():
    """A disk drifting over a clear background, outlined on frames 2 and 8 of 11."""
    frames, truth = moving_disk_sequence(n_frames=11, shape=(44, 60), noise=0.05, dc=2.0)
    keys = {2: truth[2], 8: truth[8]}
    return frames, truth, keys, tracked(frames, keys)


def test_bridges_are_the_gaps_between_neighbouring_keys():
    assert bridges({0: None, 1: None, 5: None, 9: None}) == [(1, 5), (5, 9)]
    mask = disk((10, 10), 5, 5, 2)
    assert planned_steps(12, {0: mask, 5: np.zeros_like(mask)}) == 12  # an empty key: tracked as without bridges
    assert bridges({3: None}) == []


def test_every_frame_is_tracked_and_the_keys_are_kept(clear):
    frames, truth, keys, (result, _, calls) = clear
    assert calls == planned_steps(len(frames), keys)
    for k, m in keys.items():
        assert np.array_equal(result.frames[k].mask, m) and result.frames[k].is_key
    scores = [dice(r.mask, t) for r, t in zip(result.frames, truth)]
    assert min(scores) > 0.85, scores
    for t in range(3, 8):
        assert result.frames[t].extra["bridge"] == [2, 8]
    assert "bridge" not in result.frames[0].extra and "bridge" not in result.frames[10].extra


def test_a_clear_image_is_trusted(clear):
    _, _, keys, (result, _, _) = clear
    calibration = result.frames[2].extra["calibration"]
    assert calibration["measured_on"] == "landings" and calibration["predictions"] == 2
    assert calibration["track_dice"] > 0.9 and calibration["tracked_beyond"], calibration
    # the disk's edge is plain, so the image moves the implied shape onto the keys
    assert calibration["intensity_gain"] > 0 and calibration["shape_dice"] > 0.95, calibration


def test_the_history_keeps_its_key_frames_as_the_starts_of_runs(clear):
    _, _, keys, (_, history, _) = clear
    assert all(history.frames[k].source is None for k in keys)
    runs = chains(history)
    inner = sorted(t for run in runs for t in run if t not in keys)
    assert inner == [t for t in range(11) if t not in keys]  # every other frame on one run


def test_an_image_that_shows_nothing_leaves_the_interpolated_shape_and_nothing_beyond():
    shape, rng = (44, 60), np.random.default_rng(1)
    truth = np.stack([disk(shape, 22, 11 + 3 * t, 7) for t in range(11)])
    frames = np.clip(0.5 + rng.normal(0, 0.1, truth.shape), 0, 1)  # the disk is invisible
    keys = {1: truth[1], 5: truth[5], 9: truth[9]}
    result, _, calls = tracked(frames, keys)
    assert calls == planned_steps(len(frames), keys)
    assert result.frames[1].extra["calibration"]["image_trust"] == 0.0
    shapes = interpolated_sdfs(keys, [2, 3, 4, 6, 7, 8])
    for t in shapes:
        assert np.array_equal(result.frames[t].mask, shapes[t] < 0)
        assert dice(result.frames[t].mask, truth[t]) > 0.9
    for t in (0, 10):  # beyond the outlines, where nothing can say the disk goes on
        assert not result.frames[t].mask.any() and "ended" in result.frames[t].extra
    assess(result.frames, 8)
    assert not result.frames[0].extra["suspect"]


def test_forward_only_tracks_each_gap_from_its_lower_key(clear):
    frames, _, keys, _ = clear
    result, _, calls = tracked(frames, keys, bridged=False)
    assert calls == len(frames) and all("bridge" not in r.extra for r in result.frames)
    assert result.frames[5].source == 4 and result.frames[1].source == 2


def test_calibration_trusts_a_track_that_lands_and_not_one_that_strays():
    shape = (30, 30)
    guess, truth, elsewhere = (sdf_from_mask(disk(shape, *d)) for d in ((12, 12, 5), (16, 16, 6), (8, 22, 3)))

    def predicted(shape_, track):
        return Prediction(shape_, track, truth < 0, frame=4, distance=4.0, sources=(0, 8))

    assert calibrate([predicted(guess, truth)] * 2).trust == 1.0
    assert calibrate([predicted(guess, elsewhere)] * 2).trust == 0.0
    assert calibrate([predicted(truth, guess)]).trust == 0.0  # the shape alone is right
    assert calibrate([]).trust == 0.0


def test_with_three_keys_the_inner_one_is_predicted_without_itself(clear):
    frames, truth, _, _ = clear
    keys = {1: truth[1], 5: truth[5], 9: truth[9]}
    result, _, calls = tracked(frames, keys)
    assert calls == planned_steps(len(frames), keys)
    calibration = result.frames[5].extra["calibration"]
    assert calibration["measured_on"] == "inner keys" and calibration["predictions"] == 1
    assert calibration["track_dice"] > 0.9 and calibration["tracked_beyond"], calibration
    assert min(dice(r.mask, t) for r, t in zip(result.frames, truth)) > 0.85


def test_smoothing_keeps_the_bridges(clear):
    from pfseg.config import SmootherConfig
    from pfseg.stages import smooth_tracked

    _, _, keys, (result, history, _) = clear
    bridged = [r.index for r in result.frames if "bridge" in r.extra]
    smoothed = smooth_tracked(history, result.masks, keys, SmootherConfig(trajectories=8), kept=bridged)
    for t in bridged:
        assert np.array_equal(smoothed.masks[t], result.frames[t].mask)
    assert smoothed.masks.shape == result.masks.shape


def test_a_bridged_frame_is_suspect_where_the_keys_differ_and_the_image_disagrees():
    from pfseg.tracking import FrameResult, assess
    from pfseg.tracking.quality import BRIDGE_REASON

    mask = disk((20, 20), 10, 10, 4)
    key = FrameResult(0, mask, 0.0, True)
    frames = [key]
    for t, (keys_agree, image) in enumerate([(0.9, 0.5), (0.5, 0.95), (0.5, 0.6)], start=1):
        extra = {"bridge": [0, 4], "keys_agree": keys_agree, "shape_vs_tracks": image}
        frames.append(FrameResult(t, mask, 0.0, False, source=t - 1, extra=extra))
    assess(frames, 8)
    assert [f.extra["suspect"] for f in frames] == [False, False, False, True]
    assert frames[3].extra["suspect_reasons"] == [BRIDGE_REASON]
    assert frames[1].extra["confidence"] == round(np.sqrt(0.9 * 0.5), 3)


def test_one_key_is_tracked_as_without_bridges(clear):
    from pfseg.tracking import run_schedule

    frames, truth, _, _ = clear
    config = load_config(overrides=["tracker.n_particles=8"])
    masks = []
    for drive in (track_frames, run_schedule):
        tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(3))
        try:
            masks.append(drive(tracker, frames, {4: truth[4]}).masks)
        finally:
            tracker.close()
    assert np.array_equal(*masks)


def test_a_run_that_lost_the_object_has_no_say_in_the_blend():
    from pfseg.tracking import FrameResult
    from pfseg.tracking.bridge import blended_tracks

    mask, empty = disk((40, 40), 20, 20, 8), np.zeros((40, 40), bool)
    found, lost = FrameResult(1, mask, 0.0, False), FrameResult(1, empty, 0.0, False)
    for w in (0.2, 0.5, 0.8):
        assert np.array_equal(blended_tracks(found, lost, w, 0.9, 0.9) < 0, mask)
        assert np.array_equal(blended_tracks(lost, found, w, 0.9, 0.9) < 0, mask)
    assert not (blended_tracks(lost, lost, 0.5, 0.9, 0.9) < 0).any()


def test_the_evidence_pulls_less_on_a_frame_nearer_its_key():
    from pfseg.levelset.intensity_band import intensity_ratio, refined
    from pfseg.tracking.bridge import GAIN_DISTANCE_POWER, Evidence, gain_scale

    frames, truth = moving_disk_sequence(n_frames=1, shape=(40, 40), noise=0.05)
    ratio = intensity_ratio(frames, {0: truth[0]})
    guess = sdf_from_mask(disk((40, 40), 16, 17, 6))
    evidence = Evidence(gain=2.0, distance=4.0, ratio=ratio, scores={})
    near = evidence.shape(guess, frames[0], 2.0)
    expected = refined(guess, ratio(frames[0]), 2.0 * (2.0 / 4.0) ** GAIN_DISTANCE_POWER)
    assert np.array_equal(near < 0, expected)
    assert np.array_equal(Evidence(0.0, 4.0, None, {}).shape(guess, frames[0], 2.0), guess)
    assert gain_scale(8.0, 4.0) == 1.0 and gain_scale(2.0, 4.0) == 0.25  # never beyond what was measured
