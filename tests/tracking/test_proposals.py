"""The proposals as strategies: what each draws, weighs and hands on."""

import numpy as np

from pfseg.config import load_config
from pfseg.tracking import TRACKERS
from pfseg.tracking.proposals import PROPOSALS, Css, Stp
from pfseg.tracking.warm import warm_frames


def started(proposal: str):
    config = load_config(overrides=["tracker.n_particles=6", "tracker.workers=1", f"tracker.proposal={proposal}"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    frames, disk = warm_frames()
    return tracker, tracker.start(0, frames[0], disk)[0]


def test_each_proposal_is_its_config_name():
    assert list(PROPOSALS) == ["stp", "css"] and PROPOSALS["stp"] is Stp and PROPOSALS["css"] is Css


def test_stp_moves_every_particle_and_keeps_no_modes():
    tracker, state = started("stp")
    try:
        assert isinstance(tracker.proposal, Stp) and state.css is None
        v, parents, sources = tracker.proposal.draw(tracker, state, tracker._step_dynamics(state))
        assert v.shape == state.cloud.v.shape and np.array_equal(parents, np.arange(6)) and sources is None
    finally:
        tracker.close()


def test_css_draws_from_the_key_frames_modes():
    tracker, state = started("css")
    try:
        assert isinstance(tracker.proposal, Css) and state.css is not None  # the key contour's own minimum
        v, parents, sources = tracker.proposal.draw(tracker, state, tracker._step_dynamics(state))
        assert v.shape == (6, tracker.basis.dim) and sources is not None and len(sources) == 6
        assert np.array_equal(parents, state.css.reps[sources])  # each draw moves its mode's particle
        assert tracker._mode_tracking_settings().to_convergence  # each sample optimised to its minimum
    finally:
        tracker.close()
