"""energy.illumination: field follows an object from shade into light, where fixed region means lose it."""

import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.tracking import TRACKERS, run_schedule

from ..helpers import dice, disk


def shade_to_light(n_frames=12, shape=(64, 96), seed=0):
    """A disk moving right across a gain of 0.5 -> 2.0: at the right its background outshines the key's object."""
    rng = np.random.default_rng(seed)
    cc = np.arange(shape[1])[None, :] * np.ones((shape[0], 1))
    gain = 0.5 + 1.5 * cc / (shape[1] - 1)
    truth = np.array([disk(shape, 32, 20 + 3 * t, 9) for t in range(n_frames)])
    frames = np.array([(0.2 + 0.25 * m) * gain + rng.normal(0, 0.02, shape) for m in truth])
    return frames, truth


def track(frames, truth, illumination):
    config = load_config(overrides=["tracker.n_particles=16", f"energy.illumination={illumination}"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        result = run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()
    return result


@pytest.fixture(scope="module")
def scene():
    return shade_to_light()


def test_field_follows_the_object_into_the_light(scene):
    frames, truth = scene
    result = track(frames, truth, "field")
    scores = [dice(m, t) for m, t in zip(result.masks[1:], truth[1:])]
    assert min(scores) > 0.8, scores
    # the report carries the fields: inside and outside, six coefficients each (degree 2)
    assert len(result.frames[-1].extra["illumination"]) == 12


def test_fixed_means_lose_it_there(scene):
    frames, truth = scene
    result = track(frames, truth, "none")
    scores = [dice(m, t) for m, t in zip(result.masks[1:], truth[1:])]
    assert max(scores[-3:]) < 0.5, scores


def test_where_the_contrast_fades_the_evidence_weight_falls():
    """A frame whose object has nearly the surroundings' level says less: its step reads a lower evidence weight."""
    from pfseg.tracking.illumination import illuminated

    frames, truth = shade_to_light(n_frames=2)
    # refitted freely (no pull to the last fields), so the fields follow the frame at once
    config = load_config(
        overrides=["tracker.n_particles=4", "energy.illumination=field", "energy.illumination_prior=0"]
    )
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        state, _ = tracker.start(0, frames[0], truth[0])
        args = (tracker.illumination, state, tracker.basis.translation, config)
        same = illuminated(args[0], frames[0], *args[1:])[2]
        # the object gone to its surroundings' level
        faded_frame = 0.1 + np.random.default_rng(2).normal(0, 0.02, truth[0].shape)
        faded = illuminated(args[0], faded_frame, *args[1:])[2]
    finally:
        tracker.close()
    assert same.evidence == state.evidence == 1.0
    assert faded.evidence < 0.7 and faded.flow.w_region < state.flow.w_region
