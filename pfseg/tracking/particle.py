"""Particle filters on level-set contours: deform PF-MT, affine PF-MT and Condensation.

One filter step (docs/method.md, section 3) reads as propose -> mode-track ->
reweight -> estimate -> resample:

1. propose: ``v_t = A v_{t-1} + n_t`` in the effective basis, applied to
   each particle's contour (``proposal: stp``), or a draw from the last
   frame's posterior modes with inflated Hessian covariances (``proposal:
   css``, :mod:`pfseg.tracking.css_proposal`).  While an occluder hides most of the object
   the translation noise is the one measured from the seen track, and a
   share of the particles is sent to where the seen part of the frame
   shows the object (:mod:`pfseg.tracking.redetect`); so after a slip
   (the estimate shrank suddenly and lost the key's shape);
2. mode-track: a few narrow-band level-set steps on ``E(Y_t, C) +
   d^2(C, C_hat) / Delta_r`` from the sampled contour ``C_hat``;
3. reweight: ``w_t ∝ w_{t-1} exp(-(e E + d^2(C, C_hat) + lambda d^2(C, T C_key)
   + (1 - e) d^2(C, C_{t-1})) / sigma_obs^2)``, the d^2 terms measured as
   areas of symmetric difference (mode tracking uses their smooth SDF form,
   weighted by 1 / Delta_r); ``e`` in [0, 1] is the evidence weight measured
   at the key frame (``energy.evidence``), ``C_{t-1}`` the last estimate;
   on pixels an occluder hides (``energy.occlusion``) none of the terms
   counts: neither the data nor a move of the contour can be seen there;
4. estimate: the weighted-mean SDF shifted to the particles' weighted
   median area (or the MAP particle), a probability map, ESS and the
   number of distinct modes;
5. resample when ESS < ess_threshold * N.

Under ``tracker.frame_modes`` (:mod:`pfseg.tracking.jump`) each particle also carries which model explains
its frame (seen, lit, absent, outlier): step 3 gains its predictive likelihood over the modes and draws its
new mode; step 4 leaves out the particles that show no object, and a frame most of whose weight is absent is
an empty mask.

How steps 1, 3 and 5 go is the proposal's (:mod:`pfseg.tracking.proposals`, one strategy per
``tracker.proposal``): under css, step 2 optimises each sample to convergence without the pull towards it,
and steps 3 and 5 are replaced: the samples are merged into minima weighed by Laplace mass, whose mixture
is the next proposal.

All per-particle work (move, mode tracking, cost, polygons) runs in one
worker job per particle, in compiled code free of the GIL; every random
draw is made in the calling thread.

Energies are made comparable across particles by giving them all the same
region means in a frame: from the key frame (``region_stats: fixed``) or
measured around the propagated estimate.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from ..config import Config
from ..levelset import area_preserving, edges_for, energy, kernels, region_stats, reinitialise, sdf_from_mask
from ..levelset.energy import region_gain
from ..smc import FrameParticles, ParticleHistory, Weights
from ..smc.pfmt import propagate
from .bases import AffineBasis, DeformBasis
from .css_proposal import CssModes, CssSettings, found_modes
from .dynamics import GaussMarkovModel, StepDynamics
from .filter_state import Cloud, FilterState, KeyTerms, Memory
from .filter_step import (
    MIN_SPECK_PX,
    SPECK_SHARE,
    Estimate,
    Proposal,
    SeenFrame,
    after_estimate,
    key_flow,
    key_mode_costs,
    mode_levels,
    step_result,
    typical_cost,
)
from .frame_result import FrameResult
from .illumination import predicted_motion
from .jump import ABSENT, LIT, MODE_SETS, OUTLIER, SEEN, Switching, lit_explained, mode_costs, predictive
from .lit import illumination_for_lit, lit_frame, lit_key, lit_on_window
from .modes import distinct_modes, weighted_median
from .motion import MAX_AREA_CHANGE, Persistence
from .moved import moved_each
from .occlusion import held_share, neutral_frame
from .particle_fields import illumination_of
from .particle_work import FrameWork, ModeTracking, carried_particle, mode_tracking_settings, track_particle
from .presmooth import presmoothed
from .proposals import PROPOSALS
from .quality import SHAPE_SUSPECT
from .redetect import FADED_GAIN_SHARE, MIN_GAIN_SHARE, REDETECT_HIDDEN, REDETECT_SHARE, detect
from .region_measures import particle_polygons
from .shape import ShapeMemory
from .tracker import Tracker, flow_from_config
from .window import Window, step_window


class ParticleTracker(Tracker):
    """The shared particle-filter loop; subclasses choose the basis and whether to mode-track."""

    name = "particle"
    tracks_modes = True  # False: Condensation weighs the sampled contours as they are

    def __init__(self, config: Config, rng: np.random.Generator):
        super().__init__(config, rng)
        tc = config.tracker
        self.n = tc.n_particles
        self.basis = self.make_basis()
        # placeholder means: start() fixes them from each key frame
        self.base_flow = flow_from_config(config, fixed_means=(0.0, 1.0))
        self.reach = max(config.levelset.band_width, config.energy.stats_band + 1.0)
        workers = tc.workers or os.cpu_count() or 1
        self.pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
        self.dynamics = GaussMarkovModel(self.basis, tc.ar_coef, self.reach, self.tracks_modes)
        self._history = ParticleHistory()
        self.proposal = PROPOSALS[tc.proposal]()
        # energy.illumination: field: the fields fitted for the cloud, and per particle under particle/sampled
        self.illumination = illumination_of(config.energy)
        # tracker.frame_modes: the models a particle may explain its frame with (css weighs its minima as seen;
        # under energy.illumination: field every frame is seen through its fields already: no lit mode)
        frame_modes = MODE_SETS[tc.frame_modes] if tc.proposal == "stp" else ("seen",)
        if self.illumination is not None:
            frame_modes = tuple(m for m in frame_modes if m != "lit")
        self.switching = Switching.of(frame_modes)
        self.lit_model = illumination_for_lit(config.energy) if "lit" in frame_modes else None

    def make_basis(self):
        raise NotImplementedError

    # --- helpers -------------------------------------------------------------------------

    def _map(self, fn, items):
        if self.pool is None:
            return [fn(x) for x in items]
        return list(self.pool.map(fn, items))

    def _edges(self, image):
        return edges_for(image, self.base_flow)

    def _window_edges(self, image, window: Window):
        """The edge maps of ``image`` on ``window`` (contiguous), or None."""
        rows, cols = window.slices
        full = self._edges(image)
        return None if full is None else tuple(np.ascontiguousarray(a[rows, cols]) for a in full)

    def _frame_flow(self, image, state_flow, estimate):
        """The flow of this frame: every particle shares the region means."""
        if state_flow.stats == "fixed":
            return state_flow
        c_in, c_out, spread = region_stats(image, estimate, state_flow)
        return replace(state_flow, stats="fixed", fixed_means=(c_in, c_out), fixed_spread=spread)

    def _record(self, index, source, polygons, v, weights, ancestors):
        """Store a frame's particles: ``polygons`` holds each particle's list of polygons (frame coordinates)."""
        self._history.add(FrameParticles.of(index, source, polygons, v, weights.lw, ancestors))

    # --- the tracker interface -----------------------------------------------------------

    def start(self, index, image, mask):
        raw, lit = image, None
        if self.illumination is not None:
            # the particles see every frame through its fields: the object at 1, its surroundings at 0
            lit = self.illumination.key(image, mask)
            image = lit.frame
        fields = None if lit is None else lit.fields
        key = key_flow(self.base_flow, self.config.energy, image, mask)
        flow, w, cnr, sigma = key.flow, key.weight, key.cnr, key.presmooth
        image = presmoothed(image, sigma)
        phi = reinitialise(sdf_from_mask(mask), self.reach)
        e = energy(image, phi, flow, edges=self._edges(image))
        length = max(e["length"], 1.0)
        scale = self.config.tracker.obs_scale * length
        # every level set is +reach beyond reach of the region: keep only the window around it
        window = Window.full(phi.shape).around(np.asarray(mask, bool)[None], self.reach + 1.0, phi.shape)
        phis = [phi[window.slices]] * self.n  # shared until moved: every move returns a new array
        v = np.zeros((self.n, self.basis.dim))
        weights = Weights.uniform(self.n)
        ancestors = np.full(self.n, -1)
        shape = ShapeMemory(phi, mask, self.reach)
        self.dynamics.add_run(index, self._noise_std(shape), scale)
        box = np.array(kernels.region_box(np.ascontiguousarray(phi)))
        cost_per_px, margin = 0.0, 0.0
        if self.switching.switching:
            on_window = np.ascontiguousarray(image[window.slices], dtype=np.float64)
            cost_per_px, margin = key_mode_costs(on_window, phi[window.slices], flow, self._window_edges(image, window))
        lit_terms = None
        if self.lit_model is not None:  # the lit frame mode: the key frame through its fields, and their penalty
            lit, lit_terms = self._lit_key(raw, image, mask, phi, (flow, sigma), window)
            fields = lit.fields
        terms = KeyTerms(
            flow=flow, scale=scale, shape=shape, evidence=w, presmooth=sigma, explained=key.explained, cnr=cnr,
            contrast=1.0 if lit is None else lit.contrast, noise=0.0 if lit is None else lit.noise,
            margin=margin, lit=lit_terms,
        )  # fmt: skip
        cloud = Cloud(
            phis=phis, window=window, v=v, weights=weights, ancestors=np.arange(self.n), rotations=np.zeros(self.n),
            centres=np.tile(shape.centre, (self.n, 1)), boxes=np.tile(box, (self.n, 1)),
            areas=np.full(self.n, np.count_nonzero(phis[0] < 0)),
            particle_fields=None if self.illumination is None else self.illumination.key_fields(lit, self.n),
            frame_modes=np.full(self.n, SEEN, dtype=np.int8) if self.switching.switching else None,
        )  # fmt: skip
        motion = Persistence(centres=(shape.centre,), area=float(shape.area))
        memory = Memory(estimate=phi, size=float(shape.area), motion=motion, fields=fields, cost_per_px=cost_per_px)
        state = FilterState(index, terms, cloud, memory)
        self.proposal.at_key(self, state, image, window)
        self._record(index, None, [particle_polygons(phis[0], window.origin)] * self.n, v, weights, ancestors)
        key_mask = np.asarray(mask, bool).copy()
        result = FrameResult(
            index=index,
            mask=key_mask,
            energy=e["total"],
            is_key=True,
            extra={
                "ess": float(self.n),
                "modes": 1,
                "resampled": False,
                "c_in": e["c_in"],
                "evidence_cnr": round(min(cnr, 1e6), 3),
                "evidence_weight": round(w, 4),
                "c_out": e["c_out"],
                "length": e["length"],
                "region_per_length": e["region"] / length,
            },
            probability=(key_mask * 255).astype(np.uint8),
        )
        if fields is not None:
            result.extra["illumination"] = [round(float(x), 5) for x in fields.as_vector()]
        return state, result

    def _lit_key(self, raw, image, mask, phi, seen: tuple, window: Window):
        """(the key frame's illumination fit, the lit mode's :class:`~pfseg.tracking.lit.LitKey`).

        ``raw`` is the key frame before presmoothing, ``image`` after, ``seen`` (its flow, presmoothing).
        """
        assert self.lit_model is not None  # the lit mode is on
        flow, sigma = seen
        lit = self.lit_model.key(raw, mask)
        lit_flow = key_flow(self.base_flow, self.config.energy, lit.frame, mask)
        seen_flow = self._frame_flow(image, flow, phi)  # the key's means and spread on its own frame
        inside = np.asarray(mask, bool)[window.slices]
        motion = 2.0 * self.config.tracker.translation_noise  # a step's at rest (predicted_motion)
        return lit, lit_key(self.lit_model, raw, lit, inside, seen_flow, lit_flow, sigma, window, motion)

    def _noise_std(self, shape):
        tc = self.config.tracker
        radius = np.sqrt(shape.area / np.pi)  # the key region's equivalent radius: the unit of deformation
        return self.basis.noise_std(tc.translation_noise, tc.deform_noise * radius, tc.affine_noise)

    def _mode_tracking_settings(self) -> ModeTracking:
        """The method's mode tracking as its proposal runs it (css: each sample to its minimum)."""
        return self.proposal.settings(mode_tracking_settings(self.config, self.tracks_modes), self)

    def _found_modes(self, frame, flow, edges, hold, phis, costs, prior_log_w, shape, scale) -> CssModes:
        """css: the optimised particles merged into minima and weighed (:func:`~pfseg.tracking.css_proposal.found_modes`)."""
        tc, std = self.config.tracker, self._noise_std(shape)
        css = CssSettings(tc.css_scale, tc.css_max_spread, tc.css_max_modes, tc.ar_coef)
        args = (frame, flow, edges, hold, phis, costs, prior_log_w, std, scale, self.basis, self.reach, css)
        return found_modes(*args, self._map)

    @property
    def history(self) -> ParticleHistory:
        """Every frame's particles so far, with the dynamics that moved them (saved as plain values)."""
        self._history.model = self.dynamics.to_dict()
        return self._history

    def _step_dynamics(self, state) -> StepDynamics:
        """This step's dynamics: the run's, or with the translation's measured (``tracker.motion: measured``)."""
        tc = self.config.tracker
        noise_std = self._noise_std(state.key.shape)
        if tc.motion != "measured":
            return StepDynamics(np.full(self.basis.dim, tc.ar_coef), noise_std)
        return self.dynamics.measured_step(noise_std, state.memory.motion, state.memory.hidden, tc.translation_noise)

    def _redetected(self, frame, flow, state, window, v, parents, min_share=MIN_GAIN_SHARE):
        """(states, indices moved or None): ``REDETECT_SHARE`` of the particles moved where the frame shows the object.

        Where :func:`~pfseg.tracking.redetect.detect` finds the last estimate's region over the window, particles
        drawn in this (the calling) thread get the translation there plus the dynamics' translation noise.
        """
        if flow.fixed_means is None:
            return v, None
        c_in, c_out = flow.fixed_means
        gain = region_gain(frame, c_in, c_out, flow, flow.fixed_spread)
        found = detect(gain, np.asarray(state.memory.estimate[window.slices]) < 0, self.reach + 1, min_share)
        if found is None:
            return v, None
        chosen = self.rng.choice(self.n, max(1, int(round(REDETECT_SHARE * self.n))), replace=False)
        noise = self.rng.normal(size=(len(chosen), 2)) * self.config.tracker.translation_noise
        moved = v.copy()
        moved[chosen, self.basis.translation] = (
            found.centre + window.origin - state.cloud.centres[parents[chosen]] + noise
        )
        return moved, chosen

    def _window(self, state, v, frame_shape):
        """The window of this step: the particles' regions grown by how far one step can move a contour."""
        ls = self.config.levelset
        # level-set speeds stay near a pixel per unit time
        evolved = 2.0 * self._mode_tracking_settings().iterations * ls.dt if self.tracks_modes else 0.0

        def margin(extent):
            return self.reach + (self.basis.max_displacement(v, extent) + evolved) + 2.0

        return step_window(state.cloud.boxes, state.cloud.window, margin, frame_shape)

    def step(self, index, image, state: FilterState):
        key_terms = state.key
        seen = self._seen(image, state)
        image, fields, state = seen.frame, seen.fields, seen.state

        def propose():
            with self.timer("propose"):
                return self._proposed(index, image, state, seen.raw, seen.lit, seen.fields)

        def mode_track(p):
            with self.timer("mode_track"):
                return self._mode_tracked(p)

        def increment(p, out):  # 3. reweight (css weighs the minima it found instead, below)
            with self.timer("weight"):
                return self._with_frame_modes(state, p, out[1], self.proposal.increment(p, out[1], state.key.scale))

        # 1-3: propose -> mode-track -> reweight, as every PF-MT step (pfseg.smc.pfmt)
        out = propagate(state.cloud.weights, propose, mode_track, increment)
        p, (stack, tracked) = out.proposal, out.tracked
        with self.timer("weight"):
            weights, modes = self.proposal.reweighted(self, state, p, stack, tracked, out.weights)
            chosen, W_estimate, shares = self._chosen_modes(p, stack, tracked, weights)
        # 4. estimate
        with self.timer("estimate"):
            lit = lit_explained(shares)
            est = self._estimated(image, state, p, stack, tracked, W_estimate, lit)
            est.frame_modes = shares
        with self.timer("history"):
            self._record(
                index, state.index, [t.polygons for t in tracked], est.v, weights, state.cloud.ancestors[p.parents]
            )
        # 5. resample (or css's mixture): the state the next step moves from
        thetas, mean_fields = (
            (None, None) if self.illumination is None else self.illumination.carried(tracked, weights.W)
        )
        carried = (key_terms, fields, thetas)
        new_state, resampled = self._next_state(
            index, state, p, est, (list(stack), tracked), weights, modes, carried, frame_modes=chosen
        )
        result = step_result(index, image.shape, p, est, weights.ESS, resampled)
        if fields is not None:
            reported = fields.as_vector() if mean_fields is None else mean_fields
            result.extra["illumination"] = [round(float(x), 5) for x in reported]
        return new_state, result

    def _with_frame_modes(self, state: FilterState, p: Proposal, tracked, increment):
        """3. reweight under the frame modes: each particle's predictive likelihood over its modes.

        ``increment`` is the proposal's (``-cost / sigma_obs^2``, or None
        where it weighs the particles another way); the particles' mode
        posteriors are kept on ``p`` for the draw of their new modes.
        """
        if increment is None or p.levels is None or state.cloud.frame_modes is None:
            return increment
        seen = np.array([t.cost for t in tracked])
        lit = None if p.work.lit is None else np.array([t.lit_cost for t in tracked])
        costs = mode_costs(seen, np.array([t.carried_cost for t in tracked]), p.levels, lit)
        # a particle whose region is gone shows no object: seen and lit say there is one
        gone = np.array([t.centre is None for t in tracked])
        costs[np.ix_(gone, np.array([SEEN, LIT]))] = np.inf
        p.posterior = predictive(state.cloud.frame_modes[p.parents], costs, self.switching, state.key.scale)
        p.best_cost = float(costs[:, [SEEN, LIT]].min())
        return increment + seen / state.key.scale + p.posterior.log_increment

    def _chosen_modes(self, p: Proposal, stack, tracked, weights):
        """Each particle's new frame mode, drawn from its posterior: (modes or None, the estimate's weights, shares).

        A particle whose frame ``absent`` or ``outlier`` explains carries the
        dynamics' contour on, not the tracked one (``seen`` and ``lit`` keep the tracked one); the estimate is the
        particles' that show the object (all of them when none does, so the
        memory has where it would be); the shares are the frame's
        (Rao-Blackwellised: the posteriors' weighted mean).
        """
        if p.posterior is None:
            return None, weights.W, None
        chosen = p.posterior.drawn(self.rng)
        for i in np.flatnonzero(np.isin(chosen, (ABSENT, OUTLIER))):
            stack[i] = p.sampled[i]
            tracked[i] = carried_particle(stack[i], tracked[i].rotation, p.work.window, shows=chosen[i] != ABSENT)
        p.sampled[:] = [None] * len(p.sampled)
        shown = weights.W * (chosen != ABSENT)
        W = shown / shown.sum() if shown.sum() > 0 else weights.W
        return chosen, W, p.posterior.shares(weights.W)

    def _seen(self, image, state: FilterState) -> SeenFrame:
        """The frame as the particles see it (a :class:`~pfseg.tracking.filter_step.SeenFrame`)."""
        fields, lit = state.memory.fields, None
        # each particle's own fields see the frame before the cloud's normalisation
        raw = None if state.cloud.particle_fields is None else presmoothed(image, state.key.presmooth)
        if self.lit_model is not None and fields is not None:
            tc = self.config.tracker
            motion = predicted_motion(state, self.basis.translation, tc.ar_coef, tc.translation_noise)
            lit, fields = lit_frame(self.lit_model, image, state, motion)
        if self.illumination is not None and fields is not None:
            image, fields, state = self.illumination.seen(image, state, self.basis.translation, self.config)
        return SeenFrame(presmoothed(image, state.key.presmooth), raw, fields, state, lit)

    def _proposed(self, index, image, state, raw=None, lit=None, fields=None) -> Proposal:
        """1. propose: every draw of the step, in the calling thread, so the worker threads never touch it.

        ``raw`` is the presmoothed frame before the cloud's normalisation when each particle has its own fields;
        ``lit`` the presmoothed frame through the cloud's ``fields`` for the lit frame mode, or None.
        """
        flow = self._frame_flow(image, state.key.flow, state.memory.estimate)
        step = self._step_dynamics(state)
        v, parents, sources = self.proposal.draw(self, state, step)
        if sources is None:  # what the smoother's transition density needs of this step
            self.dynamics.record(index, step)
        moved, redetected = v, None
        if state.memory.faded and sources is None:
            # the contrast faded: the object may have moved anywhere meanwhile; the whole frame is searched
            full = Window.full(image.shape)
            seen, _ = neutral_frame(np.asarray(image, dtype=np.float64), flow, state.key.explained)
            moved, redetected = self._redetected(seen, flow, state, full, v, parents, FADED_GAIN_SHARE)
        window = self._window(state, moved, image.shape)
        frame, hold, edges = self._on_window(image, flow, state, window)
        lit_window = None
        if lit is not None and state.key.lit is not None and self.lit_model is not None:
            seen_as = (flow, self._frame_flow(lit, state.key.lit.flow, state.memory.estimate))
            plain = np.ascontiguousarray(image[window.slices], dtype=np.float64)
            lit_edges = self._window_edges(lit, window)
            lit_window = lit_on_window(self.lit_model, lit, fields, plain, seen_as, state.key.lit, window, lit_edges)
        # what an occluder hides and where the object shows are read on the frame the last frame's model saw
        shown = lit_window if state.memory.lit and lit_window is not None else None
        step_frame, step_flow, step_hold = (
            (frame, flow, hold) if shown is None else (shown.frame, shown.flow, shown.hold)
        )
        share = held_share(state.memory.estimate, window, step_hold)
        # most of the object hidden in the last frame and in this one, or the last estimate slipped: some
        # particles go where the seen part of the frame shows the object (one hidden frame alone is an
        # outlier frame more often than an occluder)
        hidden_on = step_hold is not None and state.memory.hidden > REDETECT_HIDDEN and share > REDETECT_HIDDEN
        if (hidden_on or (state.memory.slipped and sources is None)) and redetected is None:
            moved, redetected = self._redetected(step_frame, step_flow, state, window, v, parents)
        # the copies onto the new window hold the GIL: made here, so the threads only run compiled moves
        previous = window.take_each(state.cloud.phis, parents.tolist(), state.cloud.window, self.reach)
        speck_area = max(MIN_SPECK_PX, SPECK_SHARE * state.key.shape.area)
        sampled = moved_each(self.basis, previous, moved, self.reach, speck_area, self._map)
        # where the evidence is weak, particles are also measured against the last estimate (its weight
        # 1 - evidence): the pose and shape memory alone let a cloud with flat weights wander off
        on_window = state.memory.estimate[window.slices]
        last_estimate = np.ascontiguousarray(on_window) if state.key.evidence < 1.0 else None
        own, predicted = (None, None)
        if self.illumination is not None:
            own, predicted = self.illumination.work(state, parents, raw, frame, hold, window, self.rng)
        prior = (state.memory.size, share)
        switching = self.switching.switching
        work = FrameWork(
            frame, flow, edges, window, state, speck_area, last_estimate=last_estimate, hold=hold, prior=prior,
            fields=own, frame_modes=switching, lit=lit_window,
        )  # fmt: skip
        levels = mode_levels(frame, flow, edges, hold, state, lit_window) if switching else None
        return Proposal(
            v, moved, parents, sources, redetected, hidden_on, work, sampled, predicted=predicted, levels=levels
        )

    def _on_window(self, image, flow, state: FilterState, window: Window):
        """The step's window of the frame: (frame (m, n) with an occluder's pixels neutral, the held pixels or None,
        the edge maps or None)."""
        frame = np.ascontiguousarray(image[window.slices], dtype=np.float64)
        frame, hold = neutral_frame(frame, flow, state.key.explained)
        return frame, hold, self._window_edges(image, window)

    def _mode_tracked(self, p: Proposal):
        """2. mode-track, and each particle's cost (in the worker threads); (stack (N, M, N'), TrackedParticles)."""
        mt = self._mode_tracking_settings()
        # each worker copies its particle into one (N, M, N') stack, which the estimate reads at once
        stack = np.empty((self.n,) + p.work.frame.shape)

        modes = p.work.state.cloud.frame_modes
        lit = np.zeros(self.n, bool) if modes is None else modes[p.parents] == LIT

        def track(i):
            predicted = None if p.predicted is None else p.predicted[i]
            out = track_particle(p.work, mt, p.parents[i], p.sampled[i], predicted, bool(lit[i]))
            stack[i] = out.phi
            # one set of level sets fewer alive: the sampled one is done with, the tracked one lives in the stack
            # (64 level sets on the window of a radius-80 object are 27 MB); under frame modes it is kept until
            # the particle's mode is drawn (absent and outlier carry it on)
            if p.levels is None:
                p.sampled[i] = None
            return replace(out, phi=stack[i])

        return stack, self._map(track, range(self.n))

    def _estimated(self, image, state, p: Proposal, stack, tracked, W, lit=False) -> Estimate:
        """4. estimate: the weighted mean at the median area, its probability map and what the next step reads.

        ``lit``: the lit frame mode explained most of the frame: what an occluder hid is read on its frame.
        """
        window, hold = p.work.window, p.work.hold
        if lit and p.work.lit is not None:
            hold = p.work.lit.hold
        mean, prob, areas = kernels.weighted_mean_probability(stack, W)
        before = state.cloud.centres[p.parents]
        centres = np.array([t.centre + window.origin if t.centre is not None else c for t, c in zip(tracked, before)])
        # the state's translation is the motion the particle really made, mode tracking included, unless its
        # region gained or lost a part (a look-alike glued on or let go): that centroid jump is not motion,
        # and carried on by the dynamics it threw the particle off
        was = state.cloud.areas[p.parents].astype(float)
        steady = np.abs(areas - was) <= MAX_AREA_CHANGE * np.maximum(was, 1.0)
        drawn = p.v[:, self.basis.translation].copy()
        v = p.moved.copy()
        v[steady, self.basis.translation] = (centres - before)[steady]
        if self.config.tracker.estimate == "map":
            est_phi = stack[int(np.argmax(W))]
        else:
            est_phi = area_preserving(mean, weighted_median(areas, W))
        e = energy(p.work.frame, est_phi, p.work.flow, edges=p.work.edges, hold=hold)
        estimate = window.paste(reinitialise(est_phi, self.reach), image.shape, self.reach)
        rotations = np.array([t.rotation for t in tracked])
        hidden, size, motion, shape_from_key = after_estimate(
            state, est_phi, estimate, window, hold, float(rotations[int(np.argmax(W))])
        )
        # shrank suddenly and lost the key's shape (cut off at the frame's edge after a turn the dynamics did
        # not foresee, a part left behind): the next step searches for the object too
        slipped = motion.area < (1.0 - MAX_AREA_CHANGE) * state.memory.motion.area and shape_from_key > SHAPE_SUSPECT
        return Estimate(
            v=v, drawn=drawn, areas=areas, centres=centres, rotations=rotations, energy=e,
            estimate=estimate, probability=np.clip(np.round(prob * 255), 0, 255).astype(np.uint8),
            modes=distinct_modes(stack, W, areas=areas), hidden=hidden, size=size, motion=motion,
            shape_from_key=shape_from_key, slipped=slipped,
        )  # fmt: skip

    def _next_state(
        self, index, state, p: Proposal, est: Estimate, tracked: tuple, weights, modes, carried: tuple, frame_modes=None
    ):
        """5. the cloud the proposal hands on (resampled, or css's minima); (FilterState, resampled).

        ``tracked`` is (the step's level sets, its TrackedParticles); ``carried`` is (the key terms as the
        key frame fixed them, the frame's illumination fields, each tracked particle's own fields or None):
        the illumination may have faded this frame's evidence, and the next step starts from the key's again.
        ``frame_modes`` (N,) each tracked particle's frame mode, or None.
        """
        key, fields, thetas = carried
        if p.redetected is not None:
            # the jump to a detection is where a particle went, not a velocity it keeps: behind an occluder the
            # velocity drawn goes on; after a slip (a turn the dynamics did not foresee) it is unknown
            est.v[p.redetected, self.basis.translation] = est.drawn[p.redetected] if p.hidden_on else 0.0
        phis, particles = tracked
        boxes = np.array([t.box for t in particles], dtype=np.int64)
        faded = state.memory.faded and p.redetected is None  # a faded search ends once a search found the object
        lit = lit_explained(est.frame_modes)
        typical = state.memory.cost_per_px
        if est.frame_modes is not None:
            typical = typical_cost(typical, p.best_cost, p.work.frame.size)
        memory = Memory(est.estimate, est.size, est.motion, est.hidden, est.slipped, fields, faded, lit, typical)
        cloud, css, resampled = self.proposal.handed_on(self, state, p, est, (phis, boxes), weights, modes)
        if thetas is not None:
            cloud.particle_fields = thetas[cloud.ancestors]
        if frame_modes is not None:
            cloud.frame_modes = frame_modes[cloud.ancestors]
        return FilterState(index, key, cloud, memory, css), resampled

    def close(self):
        if self.pool is not None:
            # on an interrupt the frame's queued particles are dropped, so the process stops within a frame
            self.pool.shutdown(wait=True, cancel_futures=True)


class DeformPFMT(ParticleTracker):
    """Translation + K arclength-spaced normal deformations sampled; the residual mode-tracked."""

    name = "deform_pfmt"

    def make_basis(self):
        return DeformBasis(self.config.tracker.K, self.config.tracker.interpolation)


class AffinePFMT(ParticleTracker):
    """The 6 affine parameters sampled; all non-affine deformation mode-tracked."""

    name = "affine_pfmt"

    def make_basis(self):
        return AffineBasis()


class Condensation(ParticleTracker):
    """Affine sampling weighted by the likelihood alone, no mode tracking (the classical baseline)."""

    name = "condensation"
    tracks_modes = False

    def make_basis(self):
        return AffineBasis()
