"""energy.illumination: field follows an object from shade into light, where fixed region means lose it."""

from contextlib import contextmanager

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


def track(frames, truth, illumination, *overrides, seed=0):
    config = load_config(overrides=["tracker.n_particles=16", f"energy.illumination={illumination}", *overrides])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(seed))
    try:
        result = run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()
    return result


@contextmanager
def started(overrides, frame, mask):
    """(tracker, key state) of a deform_pfmt started on ``frame`` with ``overrides``; closed afterwards."""
    tracker = TRACKERS["deform_pfmt"](load_config(overrides=overrides), np.random.default_rng(0))
    try:
        yield tracker, tracker.start(0, frame, mask)[0]
    finally:
        tracker.close()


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

    frames, truth = shade_to_light(n_frames=2)
    # refitted freely (no pull to the last fields), so the fields follow the frame at once
    overrides = ["tracker.n_particles=4", "energy.illumination=field", "energy.illumination_prior=0"]
    with started(overrides, frames[0], truth[0]) as (tracker, state):
        args = (tracker.illumination, state, tracker.basis.translation, tracker.config)
        same = args[0].seen(frames[0], *args[1:])[2]
        # the object gone to its surroundings' level
        faded_frame = 0.1 + np.random.default_rng(2).normal(0, 0.02, truth[0].shape)
        faded = args[0].seen(faded_frame, *args[1:])[2]
    assert same.key.evidence == state.key.evidence == 1.0
    assert faded.key.evidence < 0.7 and faded.key.flow.w_region < state.key.flow.w_region


@pytest.mark.parametrize("fit", ["particle", "sampled"])
def test_per_particle_fields_follow_the_object_too(scene, fit):
    """PF-MT over each particle's fields, and the full-dimension PF that samples them, on the same scene."""
    frames, truth = scene
    result = track(frames, truth, "field", f"energy.illumination_fit={fit}")
    scores = [dice(m, t) for m, t in zip(result.masks[1:], truth[1:])]
    assert min(scores) > 0.8, scores
    # the report carries the particles' weighted mean fields
    assert len(result.frames[-1].extra["illumination"]) == 12


def test_sampled_fields_are_drawn_from_the_seed(scene):
    frames, truth = scene
    runs = [track(frames[:4], truth[:4], "field", "energy.illumination_fit=sampled", seed=s) for s in (3, 3, 4)]
    fields = [np.array(r.frames[-1].extra["illumination"]) for r in runs]
    assert np.array_equal(fields[0], fields[1])
    assert not np.array_equal(fields[0], fields[2])


def test_each_particle_carries_its_own_fields_through_resampling():
    """After a step every particle holds (2K,) fields; resampled particles hold their ancestor's."""
    frames, truth = shade_to_light(n_frames=2)
    overrides = ["tracker.n_particles=8", "energy.illumination=field", "energy.illumination_fit=particle"]
    with started(overrides, frames[0], truth[0]) as (tracker, state):
        assert state.cloud.particle_fields.shape == (8, 12)
        assert np.allclose(state.cloud.particle_fields, state.memory.fields.as_vector())
        new, result = tracker.step(1, frames[1], state)
    assert new.cloud.particle_fields.shape == (8, 12)
    # refitted per particle given its own contour: not all the same any more
    assert np.ptp(new.cloud.particle_fields, axis=0).max() > 0
    mean = np.array(result.extra["illumination"])
    assert np.allclose(mean, new.cloud.particle_fields.mean(axis=0), atol=np.ptp(new.cloud.particle_fields) + 1e-9)


def test_after_the_contrast_faded_the_whole_frame_is_searched_for_the_object():
    """A faded step keeps the inside field and sends particles to where the frame shows the object, however far."""
    from dataclasses import replace

    shape = (90, 140)
    rng = np.random.default_rng(3)
    key, jumped = disk(shape, 45, 30, 10), disk(shape, 45, 105, 10)
    frames = [np.where(m, 0.7, 0.3) + rng.normal(0, 0.03, shape) for m in (key, jumped)]
    scores = {}
    for faded in (False, True):
        with started(["tracker.n_particles=16", "energy.illumination=field"], frames[0], key) as (tracker, state):
            after, result = tracker.step(1, frames[1], replace(state, memory=replace(state.memory, faded=faded)))
        scores[faded] = dice(result.mask, jumped)
        # found again: the search stops
        assert not after.memory.faded
    assert scores[True] > 0.8 > 0.2 > scores[False], scores


def test_a_contrast_that_fades_marks_the_state_faded_and_the_next_fit_keeps_the_inside_field():
    from dataclasses import replace

    frames, truth = shade_to_light(n_frames=2)
    # refitted freely (no pull to the last fields), so the fields follow the frame at once
    overrides = ["tracker.n_particles=4", "energy.illumination=field", "energy.illumination_prior=0"]
    with started(overrides, frames[0], truth[0]) as (tracker, state):
        faded_frame = np.full(truth[0].shape, 0.1)  # the object gone to its surroundings' level
        step = (tracker.basis.translation, tracker.config)
        _, fields, faded = tracker.illumination.seen(faded_frame, state, *step)
        # the object back at full contrast: a faded state keeps the inside field, a seen one refits it
        _, kept, _ = tracker.illumination.seen(
            frames[0], replace(faded, memory=replace(faded.memory, fields=fields)), *step
        )
        _, refit, _ = tracker.illumination.seen(
            frames[0],
            replace(faded, memory=replace(faded.memory, fields=fields, faded=False)),
            *step,
        )
    assert faded.memory.faded and not state.memory.faded
    assert np.array_equal(kept.inside, fields.inside)
    assert not np.allclose(refit.inside, fields.inside)


def test_sampled_fields_need_a_random_walk_with_finite_noise():
    from pfseg.errors import PfsegError

    overrides = ["energy.illumination=field", "energy.illumination_fit=sampled", "energy.illumination_prior=0"]
    with pytest.raises(PfsegError, match="illumination_prior"):
        TRACKERS["deform_pfmt"](load_config(overrides=overrides), np.random.default_rng(0))


def test_css_never_enters_the_faded_search_it_could_not_leave():
    """css proposals cannot jump to a detection, so a faded contrast there only lowers the evidence."""

    frames, truth = shade_to_light(n_frames=2)
    overrides = ["tracker.n_particles=4", "energy.illumination=field", "energy.illumination_prior=0"]
    flat = np.full(truth[0].shape, 0.1)
    for proposal, expected in (("stp", True), ("css", False)):
        with started([*overrides, f"tracker.proposal={proposal}"], frames[0], truth[0]) as (tracker, state):
            faded = tracker.illumination.seen(flat, state, tracker.basis.translation, tracker.config)[2]
        assert faded.memory.faded is expected and faded.key.evidence < state.key.evidence
