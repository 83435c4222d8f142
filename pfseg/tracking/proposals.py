"""How a filter step draws its particles, weighs them and hands them on: one strategy per ``tracker.proposal``.

``stp``, importance sampling from the state-transition prior: every
particle's state moved by the dynamics; the prior cancels the proposal,
so a particle's weight gains its likelihood alone; resampled when the ESS
is low.

``css``, covariance scaled sampling (:mod:`pfseg.tracking.css_proposal`):
draws from the last frame's posterior modes, their covariances inflated;
each draw optimised to its minimum, the minima merged and weighed by their
Laplace mass; their mixture is the next step's proposal (no resampling).

A strategy holds no state of its own: the modes a css step hands on live in
the filter state (:class:`~pfseg.tracking.filter_state.CssMixture`); what it
needs of the tracker (its particles' number, random generator, noise, the
modes' search) it asks the tracker passed in.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..smc import Weights, resample_if_needed
from .filter_state import Cloud, CssMixture, FilterState
from .particle_work import ModeTracking


class Stp:
    """Importance sampling from the state-transition prior."""

    name = "stp"

    def settings(self, mt: ModeTracking, tracker) -> ModeTracking:
        """Mode tracking as configured: a few steps from the sampled contour, pulled towards it."""
        return mt

    def at_key(self, tracker, state: FilterState, image, window) -> None:
        """What a run's key frame gives the proposal: nothing (the dynamics start from the key's state)."""

    def draw(self, tracker, state: FilterState, step):
        """(states (N, d), the particle each one moves, None): ``v = A v_prev + n`` from every particle."""
        return step.sample(state.cloud.v, tracker.rng), np.arange(tracker.n), None

    def increment(self, p, tracked, scale: float):
        """3. reweight: the log of ``exp(-cost / sigma_obs^2)`` each particle's weight gains."""
        return -np.array([t.cost for t in tracked]) / scale

    def reweighted(self, tracker, state: FilterState, p, stack, tracked, weights: Weights):
        """(the weights after the step, the modes handed on): the propagated weights, no modes."""
        return weights, None

    def handed_on(self, tracker, state: FilterState, p, est, tracked: tuple, weights: Weights, modes):
        """5. resample when the ESS is low: (the next cloud, no modes, whether it resampled).

        ``tracked`` holds the step's level sets and their boxes; the particles' own illumination fields
        are carried as they were (the step replaces them by the tracked ones).
        """
        phis, boxes = tracked
        tc = tracker.config.tracker
        with tracker.timer("resample"):
            ancestors, weights, resampled = resample_if_needed(weights, tc.ess_threshold, tc.resampling, tracker.rng)
            cloud = Cloud([phis[a] for a in ancestors], p.work.window, est.v[ancestors], weights, ancestors,
                          est.rotations[ancestors], est.centres[ancestors], boxes[ancestors], est.areas[ancestors],
                          state.cloud.particle_fields)  # fmt: skip
        return cloud, None, resampled


class Css(Stp):
    """Covariance scaled sampling from the last frame's posterior modes (Sminchisescu & Triggs)."""

    name = "css"

    def settings(self, mt: ModeTracking, tracker) -> ModeTracking:
        """Each sample optimised to its minimum: the mode tracking's local descent run to convergence."""
        if not tracker.tracks_modes:
            return mt
        return replace(mt, iterations=tracker.config.tracker.css_iterations, to_convergence=True)

    def at_key(self, tracker, state: FilterState, image, window) -> None:
        """The key contour's own minimum and its mixture, the first step's proposal."""
        rows, cols = window.slices
        frame = np.ascontiguousarray(image[rows, cols], dtype=np.float64)
        edges = tracker._edges(image)
        edges = None if edges is None else tuple(np.ascontiguousarray(a[rows, cols]) for a in edges)
        key = state.key
        phis, v = state.cloud.phis[:1], state.cloud.v[:1]
        modes = tracker._found_modes(frame, key.flow, edges, None, phis, np.zeros(1), np.zeros(1), key.shape, key.scale)
        mixture = modes.mixture(v, tracker._noise_std(key.shape), tracker.config.tracker.ar_coef)
        state.css = CssMixture(mixture, modes.reps)

    def draw(self, tracker, state: FilterState, step):
        """(states, the mode's particle each one moves, the mode each came from): the inflated mixture's draws."""
        if state.css is None:  # no modes to draw from (none kept): the prior
            return super().draw(tracker, state, step)
        v, modes = state.css.mixture.sample(tracker.n, tracker.config.tracker.css_scale, tracker.rng)
        return v, state.css.reps[modes], modes

    def increment(self, p, tracked, scale: float):
        """None: where a sample ends is decided by its optimisation, so no p/q weight is kept; the minima are
        weighed in :meth:`reweighted`."""
        if p.sources is None:
            return super().increment(p, tracked, scale)
        return None

    def reweighted(self, tracker, state: FilterState, p, stack, tracked, weights: Weights):
        """The minima found, each weighed by its Laplace mass and its mode's prior weight; and the minima."""
        if p.sources is None or state.css is None:
            return weights, None
        with tracker.timer("css"):
            w, prior, costs = p.work, state.css.mixture.log_weights[p.sources], np.array([t.cost for t in tracked])
            on_window = (w.frame, w.flow, w.edges, w.hold)
            modes = tracker._found_modes(*on_window, stack, costs, prior, state.key.shape, state.key.scale)
        return Weights(modes.particle_log_weights(tracker.n)), modes

    def handed_on(self, tracker, state: FilterState, p, est, tracked: tuple, weights: Weights, modes):
        """The optimised particles as they are and their minima's mixture, the next proposal (never resampled)."""
        if modes is None:
            return super().handed_on(tracker, state, p, est, tracked, weights, modes)
        phis, boxes = tracked
        mixture = modes.mixture(est.v, tracker._noise_std(state.key.shape), tracker.config.tracker.ar_coef)
        cloud = Cloud(phis, p.work.window, est.v, weights, np.arange(tracker.n), est.rotations, est.centres, boxes,
                      est.areas, state.cloud.particle_fields)  # fmt: skip
        return cloud, CssMixture(mixture, modes.reps), False


PROPOSALS = {cls.name: cls for cls in (Stp, Css)}
