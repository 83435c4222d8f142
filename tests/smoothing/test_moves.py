"""The smoother's Metropolis-Hastings moves on contours: proposals, the image terms, an outlier frame corrected."""

from dataclasses import replace

import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.errors import PfsegError
from pfseg.levelset import edges_for, sdf_from_mask
from pfseg.smoothing.frame_terms import ImageTerms, speck_area
from pfseg.smoothing.moves import Candidate, ContourMoveKernel, ContourProposal
from pfseg.stages import smooth_tracked, smoothing_moves
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.filter_step import key_flow
from pfseg.tracking.particle_work import mode_tracking_settings
from pfseg.tracking.presmooth import presmoothed
from pfseg.tracking.tracker import flow_from_config

from ..helpers import dice, disk, moving_disk_sequence
from .test_smoothing import polygons_of

OUTLIER = 5


def outlier_sequence():
    """A disk drifting right for 10 frames; frame 5 has a blob of the disk's intensity glued to its top."""
    shape = (56, 72)
    truth = np.stack([disk(shape, 28, 18 + 3 * t, 9) for t in range(10)])
    scene = truth.astype(float)
    scene[OUTLIER] = np.maximum(scene[OUTLIER], disk(shape, 16, 18 + 3 * OUTLIER, 6))
    frames = np.clip(0.2 + 0.6 * scene + np.random.default_rng(0).normal(0, 0.04, scene.shape), 0, 1)
    return frames, truth


@pytest.fixture(scope="module")
def outlier_track():
    frames, truth = outlier_sequence()
    config = load_config(overrides=["tracker.n_particles=12", "tracker.workers=1"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        result = run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()
    return config, frames, truth, result, tracker.history


def test_moves_correct_an_outlier_frame_the_filter_followed(outlier_track):
    """The filter glues the blob on at the outlier frame; moves take it off, and no other frame gets worse."""
    config, frames, truth, result, history = outlier_track
    assert dice(result.masks[OUTLIER], truth[OUTLIER]) < 0.93  # the case the moves are for
    plain = smooth_tracked(history, result.masks, [0], replace(config.smoother, trajectories=32), frames, config)
    smoother = replace(config.smoother, moves=2, trajectories=32)
    moved = smooth_tracked(history, result.masks, [0], smoother, frames, config)
    d_plain = [dice(m, t) for m, t in zip(plain.masks, truth)]
    d_moved = [dice(m, t) for m, t in zip(moved.masks, truth)]
    assert d_moved[OUTLIER] > d_plain[OUTLIER] + 0.03, (d_plain[OUTLIER], d_moved[OUTLIER])
    assert min(np.subtract(d_moved, d_plain)) > -0.01, np.round(np.subtract(d_moved, d_plain), 3)
    assert moved.moves["proposals"] > 0 and 0 < moved.moves["acceptance"] <= 1
    assert moved.frames[OUTLIER]["moved_trajectories"] > 0
    assert plain.moves is None and plain.frames[OUTLIER]["moved_trajectories"] == 0
    # the key frame is the given outline, moves or not
    np.testing.assert_array_equal(moved.masks[0], truth[0])
    # reproducible from the smoother's seed
    again = smooth_tracked(history, result.masks, [0], smoother, frames, config)
    np.testing.assert_array_equal(again.masks, moved.masks)


def test_no_frames_no_moves(outlier_track):
    config, frames, truth, result, history = outlier_track
    unmoved = smooth_tracked(history, result.masks, [0], replace(config.smoother, moves=2))
    plain = smooth_tracked(history, result.masks, [0], config.smoother, frames, config)
    assert config.smoother.moves == 0  # the default: backward simulation alone
    assert unmoved.moves is None
    np.testing.assert_array_equal(unmoved.masks, plain.masks)


def test_image_terms_are_the_filters():
    """The key frame's flow, presmoothing and edges as the filter builds them; no held pixels without an occluder."""
    frames, truth = moving_disk_sequence(4, shape=(48, 56))
    config = load_config()
    terms = ImageTerms(config, frames, {0: truth[0]}, truth)
    kf = key_flow(flow_from_config(config, fixed_means=(0.0, 1.0)), config.energy, frames[0], truth[0])
    t = terms.frame(2, 1, 0)
    assert t.flow == kf.flow and t.hold is None
    image = presmoothed(frames[2], kf.presmooth)
    np.testing.assert_allclose(t.image, image)
    expected = edges_for(image, kf.flow)
    assert (t.edges is None) == (expected is None)
    assert terms.frame(2, 1, 0) is t  # kept for the frame asked last
    # a contour on the object costs less than one beside it
    here, beside = sdf_from_mask(truth[2]), sdf_from_mask(np.roll(truth[2], 8, axis=1))
    assert t.energy(here) < t.energy(beside)
    window = t.on((4, 40, 6, 50))
    assert window.image.shape == (36, 44)


def test_illumination_fields_are_refused():
    frames, truth = moving_disk_sequence(3)
    config = load_config(overrides=["energy.illumination=field"])
    with pytest.raises(ValueError, match="illumination"):
        ImageTerms(config, frames, {0: truth[0]}, truth)
    with pytest.raises(PfsegError, match="smoother.moves: 0"):
        smoothing_moves(config, 1, frames, {0: truth[0]}, truth, history=type("H", (), {"model": {}})())


def test_the_proposals_state_is_the_dynamics_conditional_given_both_neighbours(outlier_track):
    """Mean and std of the state proposal: the product N(v; a v_prev, s^2) N(v_next; a v, s^2), checked on a grid."""
    config, frames, truth, result, history = outlier_track
    from pfseg.tracking.dynamics import GaussMarkovModel

    model = GaussMarkovModel.from_dict(history.model)
    terms = ImageTerms(config, frames, {0: truth[0]}, result.masks)
    kernel = ContourMoveKernel(
        list(range(10)), model, terms, mode_tracking_settings(config, True), 3.0, frames.shape[1:]
    )
    d = model.dim
    prev = Candidate(polygons_of(truth[2]), np.linspace(-1, 1, d))
    nxt = Candidate(polygons_of(truth[4]), np.linspace(2, 0, d))
    q = ContourProposal(kernel, 3, prev, nxt)
    into, out = model.step(3, 0), model.step(4, 0)
    for k in range(d):
        grid = np.linspace(-6, 6, 24001)
        log_p = -0.5 * ((grid - into.a[k] * prev.v[k]) / into.std[k]) ** 2
        log_p += -0.5 * ((nxt.v[k] - out.a[k] * grid) / out.std[k]) ** 2
        p = np.exp(log_p - log_p.max())
        p /= p.sum()
        mean = (grid * p).sum()
        assert q.mean[k] == pytest.approx(mean, abs=1e-3)
        assert q.std[k] == pytest.approx(np.sqrt(((grid - mean) ** 2 * p).sum()), rel=1e-3)
    # its samples: a carried or a between contour near the neighbours, with the state drawn
    rng = np.random.default_rng(0)
    made = {q.sample(rng).made for _ in range(12)}
    assert made == {"carried", "between"}
    between = next(c for c in (q.sample(rng) for _ in range(20)) if c.made == "between")
    halfway = np.zeros(frames.shape[1:], bool)
    from pfseg.levelset import sdf_from_polygons

    halfway = sdf_from_polygons(between.polygons, frames.shape[1:]) < 0
    assert dice(halfway, truth[3]) > 0.95  # halfway between frames 2 and 4 is frame 3
    # the last frame of a run has no following neighbour: carried only
    last = ContourProposal(kernel, 9, prev, None)
    assert {last.sample(rng).made for _ in range(5)} == {"carried"}
    assert speck_area(truth[0]) >= 3.0


def test_an_empty_neighbour_or_state_is_carried_and_weighed(outlier_track):
    """A region gone (an object that shrank away) is a neighbour and a state like any other."""
    config, frames, truth, result, history = outlier_track
    from pfseg.tracking.dynamics import GaussMarkovModel

    model = GaussMarkovModel.from_dict(history.model)
    terms = ImageTerms(config, frames, {0: truth[0]}, result.masks)
    kernel = ContourMoveKernel(
        list(range(10)), model, terms, mode_tracking_settings(config, True), 3.0, frames.shape[1:]
    )
    empty = Candidate([], np.zeros(model.dim))
    full = Candidate(polygons_of(truth[4]), np.zeros(model.dim))
    rng = np.random.default_rng(1)
    for previous, following in ((empty, full), (full, empty), (empty, empty)):
        q = ContourProposal(kernel, 3, previous, following)
        made = [q.sample(rng) for _ in range(4)]
        assert {c.made for c in made} == {"carried"}
        log_p = kernel.log_target(3, [full, *made], previous, following)
        assert log_p.shape == (5,) and not np.isnan(log_p).any()


def test_halfway_contours_are_mode_tracked_only_with_a_pull(outlier_track):
    """smoother.halfway_pull 0 keeps the halfway contour; a pull mode-tracks it, the harder the closer it stays."""
    config, frames, truth, result, history = outlier_track
    from pfseg.levelset import sdf_from_polygons
    from pfseg.tracking.dynamics import GaussMarkovModel

    model = GaussMarkovModel.from_dict(history.model)
    terms = ImageTerms(config, frames, {0: truth[0]}, result.masks)
    mt = mode_tracking_settings(config, True)
    prev = Candidate(polygons_of(truth[2]), np.zeros(model.dim))
    nxt = Candidate(polygons_of(truth[6]), np.zeros(model.dim))  # two frames apart: halfway is not frame 4 exactly

    def halfway(pull):
        kernel = ContourMoveKernel(list(range(10)), model, terms, mt, 3.0, frames.shape[1:], pull)
        c = kernel.proposed(4, prev, nxt, np.zeros(model.dim), between=True)
        return sdf_from_polygons(c.polygons, frames.shape[1:]) < 0

    # 60 x the filter's pull (1 / (16 x reach)) keeps dt x weight below 1: the explicit step stays stable
    raw, soft, stiff = halfway(0.0), halfway(1.0), halfway(60.0)
    assert not np.array_equal(raw, soft)  # mode-tracked towards frame 4's data
    assert dice(stiff, raw) > dice(soft, raw) and dice(stiff, raw) > 0.95
    moves = smoothing_moves(config, 1, frames, {0: truth[0]}, result.masks, history, halfway_pull=7.0)
    assert moves.halfway_pull == 7.0
