"""Particle filters on level-set contours: deform PF-MT, affine PF-MT and Condensation.

One filter step (docs/method.md, section 3) reads as propose -> mode-track ->
reweight -> estimate -> resample:

1. propose: ``v_t = A v_{t-1} + n_t`` in the effective basis, applied to
   each particle's contour (``proposal: stp``), or a draw from the last
   frame's posterior modes with inflated Hessian covariances, weighted by
   p/q (``proposal: css``).  While an occluder hides most of the object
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
5. resample when ESS < ess_threshold * N (under css the modes' mixture
   takes its place).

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
from dataclasses import dataclass, replace

import numpy as np

from ..config import Config
from ..levelset import area_preserving, edge_map, energy, evolve, kernels, region_stats, reinitialise, sdf_from_mask
from ..levelset.energy import (
    UNEXPLAINED_REACH,
    Explained,
    evidence,
    evidence_weight,
    explained_range,
    neutralised,
    region_gain,
)
from ..smc import FrameParticles, ParticleHistory, Weights, pack_polygons, resample_if_needed
from ..smc.css import GaussianMixture, covariance_from_hessian, hessian
from ..smc.gaussian import log_diagonal_normal
from .base import FrameResult, Tracker, flow_from_config
from .bases import AffineBasis, DeformBasis
from .dynamics import GaussMarkovModel, StepDynamics
from .motion import MAX_AREA_CHANGE, MAX_HIDDEN, Persistence
from .quality import SHAPE_SUSPECT
from .redetect import REDETECT_HIDDEN, REDETECT_SHARE, detect
from .regions import (
    centroid,
    distinct_modes,
    drop_unsupported,
    held_share,
    mode_groups,
    moved_without_specks,
    particle_polygons,
    presmooth_sigma,
    presmoothed,
    remembered_size,
    symmetric_difference,
    weighted_median,
)
from .shape import ShapeMemory
from .single import fixed_flow
from .window import Window


@dataclass
class FilterState:
    index: int  # the frame these particles belong to
    phis: list  # N signed distances of the current particles, on ``window``
    window: Window  # the part of the frame the particles' level sets cover
    v: np.ndarray  # (N, d) effective-basis velocities
    weights: Weights
    ancestors: np.ndarray  # (N,) index in the stored previous frame each particle descends from
    flow: object  # the key frame's flow (fixed means when configured)
    estimate: np.ndarray  # (M, N) signed distance of the last estimate, on the whole frame
    scale: float  # sigma_obs^2: the energy scale of the likelihood
    shape: ShapeMemory  # the key frame's shape, carried to each particle's pose
    rotations: np.ndarray  # (N,) rotation of each particle's pose relative to the key frame
    centres: np.ndarray  # (N, 2) centroid of each particle's region, in frame coordinates
    boxes: np.ndarray  # (N, 4) bounding box (r0, r1, c0, c1) of each particle's region, in frame coordinates
    mixture: GaussianMixture | None = None  # css: the posterior's modes over the next step's basis state
    reps: np.ndarray | None = None  # css: the particle (index into phis) each mode's contour is
    evidence: float = 1.0  # weight of the image energy, measured at the key frame (energy.evidence)
    presmooth: float = 0.0  # Gaussian std (pixels) of the frames the particles see, set at the key frame
    explained: Explained | None = None  # energy.occlusion: the intensities the key frame showed (None: off)
    size: float = 0.0  # the area the object is believed to have: the estimates' where the image showed them
    motion: Persistence = Persistence()  # how far a translation velocity carries, measured from the estimates
    hidden: float = 0.0  # share of the estimate's outline an occluder hid
    slipped: bool = False  # the estimate shrank suddenly and lost the key's shape: the cloud may have lost it
    areas: np.ndarray | None = None  # (N,) each particle's region in pixels


class ParticleTracker(Tracker):
    """The shared particle-filter loop; subclasses choose the basis and whether to mode-track."""

    name = "particle"
    mode_tracking = True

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
        self.dynamics = GaussMarkovModel(self.basis, tc.ar_coef, self.reach, self.mode_tracking)
        self._history = ParticleHistory()

    def make_basis(self):
        raise NotImplementedError

    # --- helpers -------------------------------------------------------------------------

    def _map(self, fn, items):
        if self.pool is None:
            return [fn(x) for x in items]
        return list(self.pool.map(fn, items))

    def _edges(self, image):
        f = self.base_flow
        return edge_map(image, f.edge_sigma, f.edge_lambda) if f.w_edge > 0 else None

    def _frame_flow(self, image, state_flow, estimate):
        """The flow of this frame: every particle shares the region means."""
        if state_flow.stats == "fixed":
            return state_flow
        c_in, c_out, spread = region_stats(image, estimate, state_flow)
        return replace(state_flow, stats="fixed", fixed_means=(c_in, c_out), fixed_spread=spread)

    def _record(self, index, source, polygons, v, weights, ancestors):
        """Store a frame's particles: ``polygons`` holds each particle's list of polygons (frame coordinates)."""
        pts, off, parts = pack_polygons(polygons)
        self._history.add(
            FrameParticles(
                index=index,
                source=source,
                points=pts,
                offsets=off,
                parts=parts,
                states=v.astype(np.float32),
                log_weights=weights.lw.copy(),
                ancestors=ancestors.astype(np.int32),
            )
        )

    # --- the tracker interface -----------------------------------------------------------

    def start(self, index, image, mask):
        cnr = evidence(image, mask, self.config.energy.stats_band)
        sigma = presmooth_sigma(mask, self.config.energy.presmooth)
        image = presmoothed(image, sigma)
        explained = None
        if self.config.energy.occlusion == "neutral":
            # a key region thinner than the smoothing has its inside pulled towards the outside: its own pixels
            # lie past it
            beyond_inside = -float(sdf_from_mask(mask).min()) >= UNEXPLAINED_REACH
            explained = explained_range(image, mask, self.config.energy.stats_band, beyond_inside)
        flow = self.base_flow
        if flow.stats == "fixed":
            flow = fixed_flow(flow, image, mask, self.config.energy.stats_band)
        # where the image says little, its energy counts little against the prior (dynamics, shape memory)
        w = evidence_weight(cnr) if self.config.energy.evidence == "measured" else 1.0
        flow = replace(flow, w_region=flow.w_region * w, mu=flow.mu * w, w_edge=flow.w_edge * w)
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
        state = FilterState(
            index,
            phis,
            window,
            v,
            weights,
            np.arange(self.n),
            flow,
            phi,
            scale,
            shape,
            np.zeros(self.n),
            np.tile(shape.centre, (self.n, 1)),
            np.tile(box, (self.n, 1)),
            evidence=w,
            presmooth=sigma,
            explained=explained,
            size=float(shape.area),
            motion=Persistence(centres=(shape.centre,), area=float(shape.area)),
            areas=np.full(self.n, np.count_nonzero(phis[0] < 0)),
        )
        if self.config.tracker.proposal == "css":
            rows, cols = window.slices
            frame = np.ascontiguousarray(image[rows, cols], dtype=np.float64)
            edges = self._edges(image)
            edges = None if edges is None else tuple(np.ascontiguousarray(a[rows, cols]) for a in edges)
            state.mixture, state.reps = self._posterior_mixture(
                frame, flow, edges, phis[:1], v[:1], np.ones(1), shape, scale
            )
        self._record(index, None, [particle_polygons(phis[0], window.origin)] * self.n, v, weights, ancestors)
        key_mask = np.asarray(mask, bool).copy()
        result = FrameResult(
            index=index,
            mask=key_mask,
            energy=e["total"],
            is_key=True,
            source=None,
            seconds=0.0,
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
        return state, result

    def _noise_std(self, shape):
        tc = self.config.tracker
        radius = np.sqrt(shape.area / np.pi)  # the key region's equivalent radius: the unit of deformation
        return self.basis.noise_std(tc.translation_noise, tc.deform_noise * radius, tc.affine_noise)

    @property
    def history(self) -> ParticleHistory:
        """Every frame's particles so far, with the dynamics that moved them (saved as plain values)."""
        self._history.model = self.dynamics.to_dict()
        return self._history

    def _propose(self, state, step: StepDynamics):
        """Basis states of the new particles, the particle each moves, and log p/q (None for the prior).

        ``step`` is this step's dynamics (:meth:`_step_dynamics`).  ``stp`` samples the state-transition prior ``v = A v_prev + n`` from
        every particle.  ``css`` samples the mixture of the last frame's
        modes, covariances inflated by ``css_scale^2``: a (mode, v) pair has
        prior density ``W_m N(v; A v_m, Sigma_s)`` and proposal density
        ``W_m N(v; A v_m, s^2 Sigma_m)``, whose ratio corrects the weights
        so the filter stays a valid importance sampler.
        """
        tc = self.config.tracker
        if tc.proposal == "css" and state.mixture is not None:
            v, modes = state.mixture.sample(self.n, tc.css_scale, self.rng)
            mean = state.mixture.means[modes]
            run_std = self._noise_std(state.shape)
            log_prior = np.log(state.mixture.weights[modes]) + log_diagonal_normal(v, mean, run_std)
            return v, state.reps[modes], log_prior - state.mixture.log_density(v, tc.css_scale, modes)
        return step.sample(state.v, self.rng), np.arange(self.n), None

    def _step_dynamics(self, state) -> StepDynamics:
        """This step's dynamics: AR coefficients (:meth:`_ar`) and noise std (:meth:`_step_std`)."""
        a = self._ar(state)
        return StepDynamics(a, self._step_std(state, a))

    def _step_std(self, state, a):
        """(d,) noise std of this step's dynamics (``a`` its AR coefficients): the run's, the translation's
        measured while the object is hidden.

        Where the image shows the object, mode tracking corrects the pose and
        the configured translation noise covers sudden turns.  Where an
        occluder hides it, nothing corrects the cloud: drawn with that noise
        it spreads along the occluder, the particles that stray out of it
        are the only ones charged, and the cloud's velocity is shaped by
        that alone (the occluder kind's development seeds lost the object
        behind the bar this way).  There the translation's innovation is the
        one measured from the seen track (``tracker.motion: measured``).
        """
        tc = self.config.tracker
        std = self._noise_std(state.shape)
        if tc.motion == "measured" and state.hidden > MAX_HIDDEN:
            std = std.copy()
            std[self.basis.translation] = state.motion.innovation_std(
                a[self.basis.translation][0], tc.translation_noise
            )
        return std

    def _ar(self, state):
        """(d,) AR coefficients of the dynamics: ``ar_coef``, the translation's measured (``tracker.motion``)."""
        tc = self.config.tracker
        a = np.full(self.basis.dim, tc.ar_coef)
        if tc.motion == "measured":
            a[self.basis.translation] = state.motion.coefficient(tc.ar_coef, tc.translation_noise)
        return a

    def _posterior_mixture(self, frame, flow, edges, phis, v, W, shape, scale):
        """css: the heaviest modes of this frame's particles as a Gaussian mixture over the next basis state.

        Each mode's posterior covariance is the inverse of the cost's Hessian
        (energy / sigma_obs^2 of the mode's contour moved by a basis state,
        forward finite differences with the dynamics' noise std as steps)
        plus the dynamics' prior precision, its eigenvalues floored so that,
        inflated by ``css_scale``, no direction's std exceeds
        ``css_max_spread`` noise std; the proposal's covariance is that
        carried one step by the dynamics (``a^2 Sigma_post + Sigma_s``).
        Returns (mixture, representative particles).
        """
        tc = self.config.tracker
        std = self._noise_std(shape)
        # inflated by css_scale, no direction may spread wider than css_max_spread noise std
        floor = (tc.css_scale / (tc.css_max_spread * float(std.max()))) ** 2
        window = (0, frame.shape[0], 0, frame.shape[1])
        groups = mode_groups(np.asarray(phis), W)[: tc.css_max_modes]
        means, covs, masses, reps = [], [], [], []
        for rep, members in groups:

            def cost(points, rep=rep):
                return np.array(
                    self._map(
                        lambda x: (
                            energy(frame, self.basis.apply(phis[rep], x, self.reach), flow, edges=edges, window=window)[
                                "total"
                            ]
                            / scale
                        ),
                        points,
                    )
                )

            H = hessian(cost, np.zeros(self.basis.dim), std, scheme="forward")
            w = W[members]
            means.append(tc.ar_coef * (w @ v[members]) / max(w.sum(), 1e-300))
            # the mode's posterior covariance (the cost's Hessian and the dynamics' prior together), carried
            # one step by the dynamics: a^2 Sigma_post + Sigma_s
            posterior = covariance_from_hessian(H + np.diag(1.0 / std**2), floor)
            covs.append(tc.ar_coef**2 * posterior + np.diag(std**2))
            masses.append(max(w.sum(), 1e-300))
            reps.append(rep)
        mixture = GaussianMixture(np.array(means), np.array(covs), np.log(np.array(masses) / np.sum(masses)))
        return mixture, np.array(reps)

    def _redetected(self, frame, flow, state, window, v, parents):
        """Basis states with a share of the particles moved to where the seen frame shows the object.

        The last estimate's region is searched for over the window
        (:func:`~pfseg.tracking.redetect.detect`); where it is found,
        ``REDETECT_SHARE`` of the particles, drawn in this (the calling)
        thread, get the translation that takes their contour there, plus
        the dynamics' translation noise.  Returns (states, indices of the
        moved particles or None).
        """
        if flow.fixed_means is None:
            return v, None
        c_in, c_out = flow.fixed_means
        gain = region_gain(frame, c_in, c_out, flow, flow.fixed_spread)
        found = detect(gain, np.asarray(state.estimate[window.slices]) < 0, self.reach + 1)
        if found is None:
            return v, None
        chosen = self.rng.choice(self.n, max(1, int(round(REDETECT_SHARE * self.n))), replace=False)
        noise = self.rng.normal(size=(len(chosen), 2)) * self.config.tracker.translation_noise
        moved = v.copy()
        moved[chosen, self.basis.translation] = found.centre + window.origin - state.centres[parents[chosen]] + noise
        return moved, chosen

    def _window(self, state, v, frame_shape):
        """The window of this step: the particles' regions grown by how far one step can move a contour."""
        tc, ls = self.config.tracker, self.config.levelset
        boxes = state.boxes[state.boxes[:, 1] > state.boxes[:, 0]]  # particles whose region is not empty
        if len(boxes) == 0:
            return state.window
        union = Window(int(boxes[:, 0].min()), int(boxes[:, 1].max()), int(boxes[:, 2].min()), int(boxes[:, 3].max()))
        extent = 0.5 * float(np.hypot(union.r1 - 1 - union.r0, union.c1 - 1 - union.c0))  # half the regions' diagonal
        moved = self.basis.max_displacement(v, extent)
        if self.mode_tracking:
            moved += 2.0 * tc.mt_iterations * ls.dt  # level-set speeds stay near a pixel per unit time
        return union.grown(self.reach + moved + 2.0, frame_shape)

    def _track_particle(
        self,
        parent,
        frame,
        flow,
        edges,
        sampled,
        window,
        state,
        speck_area,
        last_estimate=None,
        hold=None,
        prior=(None, 0.0),
    ):
        """Mode-track a particle from its sampled level set and measure its cost; runs in a worker thread.

        ``parent`` is the index in ``state`` of the particle it was moved from.

        The key shape is carried to the sampled contour's pose; a few
        narrow-band steps go towards the data, the sampled contour and the
        carried shape (two quadratic pulls make one, towards their weighted
        mean); then ``E + d^2(C, C_hat) + lambda d^2(C, T C_key)``, the d^2
        terms as areas of symmetric difference, in the pixel units of the
        region energy, so a local leak or cut costs what it gains (a
        band-averaged SDF gap would dilute it).  The region energy is summed
        over the whole window: every particle's, so they compare fairly (a
        band sum favours shorter contours).  ``last_estimate`` (the last estimate
        on the window, given where the evidence weight is below 1) adds
        ``(1 - evidence) d^2(C, C_prev)``: with little evidence the particles'
        weights are flat, and a cloud free in pose wandered off.

        Returns (level set, rotation of the pose, centroid or None, cost, polygons, bounding box in the
        frame).
        """
        tc, ls = self.config.tracker, self.config.levelset
        rotation, shape_phi, carried = state.rotations[parent], sampled, None
        if tc.shape_weight > 0:
            carried, rotation = state.shape.carried(sampled, rotation, window, *prior)
            shape_phi = sampled if carried is None else carried
        phi = sampled
        if self.mode_tracking and tc.mt_iterations > 0:
            pull = 1.0 / (tc.residual_var * self.reach)
            anchor = (sampled + tc.shape_weight * shape_phi) / (1.0 + tc.shape_weight)
            phi = evolve(
                sampled,
                frame,
                flow,
                tc.mt_iterations,
                band_width=ls.band_width,
                dt=ls.dt,
                reinit_every=ls.reinit_every,
                edges=edges,
                anchor=anchor,
                anchor_weight=pull * (1.0 + tc.shape_weight),
                reinit_start=False,
                speck_area=speck_area,
                hold=hold,
            )
            if hold is not None and prior[1] > 0 and tc.shape_weight > 0:
                # the hidden part is where the seen part says the object is: the key shape fitted to what is seen
                fitted = state.shape.fitted_to_seen(phi, hold, rotation, window, *prior)
                if fitted is not None:
                    phi = reinitialise(np.where(hold > 0, fitted, phi), self.reach)
            phi = drop_unsupported(phi, sampled, self.reach)
        window_box = (0, frame.shape[0], 0, frame.shape[1])
        cost = energy(frame, phi, flow, edges=edges, window=window_box, hold=hold)["total"]
        if self.mode_tracking:
            cost += symmetric_difference(phi, sampled, hold)
        if tc.shape_weight > 0:
            # a region gone (nothing to carry the key shape to) differs from the key shape by all of it, at the
            # size the object was believed to have: left free, an empty particle cost less than one that had
            # to move to the object
            lost = tc.shape_weight * state.size if carried is None else 0.0
            cost += tc.shape_weight * symmetric_difference(phi, shape_phi, hold) + lost
        if last_estimate is not None:
            # the part of the prior the image cannot outweigh where it says little: stay near the last estimate
            cost += (1.0 - state.evidence) * symmetric_difference(phi, last_estimate)
        r0, r1, c0, c1 = kernels.region_box(phi)
        box = (r0 + window.r0, r1 + window.r0, c0 + window.c0, c1 + window.c0) if r1 > r0 else (0, 0, 0, 0)
        return phi, rotation, centroid(phi), cost, particle_polygons(phi, window.origin), box

    def _neutral(self, frame, flow, state):
        """The frame with what the key frame did not show (an occluder) made neutral, and those pixels (uint8 or None).

        There the hidden contour follows its prior (``energy.occlusion``).
        """
        if state.explained is None:
            return frame, None
        frame, hold = neutralised(frame, *flow.fixed_means, state.explained)
        return frame, (hold.astype(np.uint8) if hold.any() else None)

    def _after_estimate(self, state, est_phi, estimate, window, hold, rotation):
        """What a new estimate tells the next step: (hidden share, believed size, motion, shape_from_key).

        The believed size follows the estimate where the image shows the
        outline and keeps where it does not; the motion persistence is
        measured where it was seen; ``shape_from_key`` (for the suspect
        flags) is how far the estimate is from the key shape at its own
        affine pose: a scale or viewpoint change is not, a glued neighbour
        or a lost part is.
        """
        hidden = held_share(estimate, window, hold)
        area = float((estimate < 0).sum())
        size = remembered_size(state.size, area, hidden)
        centre = centroid(est_phi)
        motion = state.motion.updated(None if centre is None else centre + window.origin, hidden, area)
        carried, _ = state.shape.carried(est_phi, rotation, window)
        shape_from_key = symmetric_difference(est_phi, carried) / area if carried is not None and area else 1.0
        return hidden, size, motion, shape_from_key

    def step(self, index, image, state: FilterState):
        image = presmoothed(image, state.presmooth)
        tc = self.config.tracker
        timer = self.timer
        with timer("propose"):
            full_edges = self._edges(image)
            flow = self._frame_flow(image, state.flow, state.estimate)
            # 1. propose (all draws here, in the calling thread, so threads never touch the generator)
            step = self._step_dynamics(state)
            v, parents, correction = self._propose(state, step)
            if correction is None:  # what the smoother's transition density needs of this step
                self.dynamics.record(index, step)
            window = self._window(state, v, image.shape)
            rows, cols = window.slices
            frame = np.ascontiguousarray(image[rows, cols], dtype=np.float64)
            frame, hold = self._neutral(frame, flow, state)
            share = held_share(state.estimate, window, hold)
            prior = (state.size, share)
            # most of the object hidden in the last frame and in this one, or the last estimate slipped: some
            # particles go where the seen part of the frame shows the object (one hidden frame alone is an
            # outlier frame more often than an occluder)
            hidden_on = hold is not None and state.hidden > REDETECT_HIDDEN and share > REDETECT_HIDDEN
            moved, redetected = (
                self._redetected(frame, flow, state, window, v, parents)
                if (hidden_on or state.slipped) and correction is None
                else (v, None)
            )
            edges = None if full_edges is None else tuple(np.ascontiguousarray(a[rows, cols]) for a in full_edges)
            # the copies onto the new window hold the GIL: made here, so the threads only run compiled moves
            previous = [window.take(state.phis[p], state.window, self.reach) for p in parents]
            # islands and holes below 0.5 % of the key region are noise
            speck_area = max(3.0, 0.005 * state.shape.area)
            sampled = self._map(
                lambda i: moved_without_specks(self.basis, previous[i], moved[i], self.reach, speck_area), range(self.n)
            )

        with timer("mode_track"):
            # 2. mode-track, and each particle's cost (both in the worker threads)
            # where the evidence is weak, particles are also measured against the last estimate (its weight
            # 1 - evidence): the pose and shape memory alone let a cloud with flat weights wander off
            last_estimate = np.ascontiguousarray(state.estimate[rows, cols]) if state.evidence < 1.0 else None
            # each worker copies its particle into one (N, M, N') stack, which the estimate reads at once
            stack = np.empty((self.n,) + frame.shape)

            def track(i):
                out = self._track_particle(
                    parents[i], frame, flow, edges, sampled[i], window, state, speck_area, last_estimate, hold, prior
                )
                stack[i] = out[0]
                return out

            tracked = self._map(track, range(self.n))
            phis = list(stack)
            rotations = np.array([t[1] for t in tracked])
            before = state.centres[parents]
            centres = np.array([t[2] + window.origin if t[2] is not None else p for t, p in zip(tracked, before)])
            boxes = np.array([t[5] for t in tracked], dtype=np.int64)

        with timer("weight"):
            # 3. reweight: log of exp(-cost / sigma_obs^2)
            delta = -np.array([t[3] for t in tracked]) / state.scale
            if correction is None:
                weights = state.weights.add(delta - delta.max())
            else:  # css: the mixture carries the previous weights; p/q corrects for sampling from it
                weights = Weights(delta + correction - np.max(delta + correction))
            W = weights.W

        with timer("estimate"):
            # 4. estimate
            mean, prob, areas = kernels.weighted_mean_probability(stack, W)
            # the state's translation is the motion the particle really made, mode tracking included, unless its
            # region gained or lost a part (a look-alike glued on or let go): that centroid jump is not motion,
            # and carried on by the dynamics it threw the particle off
            was = state.areas[parents].astype(float)
            steady = np.abs(areas - was) <= MAX_AREA_CHANGE * np.maximum(was, 1.0)
            drawn = v[:, self.basis.translation].copy()
            v = moved.copy()
            v[steady, self.basis.translation] = (centres - before)[steady]
            if tc.estimate == "map":
                est_phi = phis[int(np.argmax(W))]
            else:
                est_phi = area_preserving(mean, weighted_median(areas, W))
            e = energy(frame, est_phi, flow, edges=edges, hold=hold)
            probability = np.clip(np.round(prob * 255), 0, 255).astype(np.uint8)
            ess = weights.ESS
            estimate = window.paste(reinitialise(est_phi, self.reach), image.shape, self.reach)
            modes = distinct_modes(stack, W, areas=areas)
            hidden, size, motion, shape_from_key = self._after_estimate(
                state, est_phi, estimate, window, hold, float(rotations[int(np.argmax(W))])
            )
            # shrank suddenly and lost the key's shape (cut off at the frame's edge after a turn the dynamics did
            # not foresee, a part left behind): the next step searches for the object too
            slipped = motion.area < (1.0 - MAX_AREA_CHANGE) * state.motion.area and shape_from_key > SHAPE_SUSPECT

        with timer("history"):
            self._record(index, state.index, [t[4] for t in tracked], v, weights, state.ancestors[parents])
        if redetected is not None:
            # the jump to a detection is where a particle went, not a velocity it keeps: behind an occluder the
            # velocity drawn goes on; after a slip (a turn the dynamics did not foresee) it is unknown
            v[redetected, self.basis.translation] = drawn[redetected] if hidden_on else 0.0

        if tc.proposal == "css":
            with timer("css"):
                # 5. css: the next proposal is the posterior's modes; it replaces resampling
                mixture, reps = self._posterior_mixture(frame, flow, edges, phis, v, W, state.shape, state.scale)
                resampled = False
                new_state = FilterState(
                    index,
                    phis,
                    window,
                    v,
                    weights,
                    np.arange(self.n),
                    state.flow,
                    estimate,
                    state.scale,
                    state.shape,
                    rotations,
                    centres,
                    boxes,
                    mixture,
                    reps,
                    evidence=state.evidence,
                    presmooth=state.presmooth,
                    explained=state.explained,
                    size=size,
                    motion=motion,
                    areas=areas,
                    hidden=hidden,
                    slipped=slipped,
                )
        else:
            with timer("resample"):
                # 5. resample
                ancestors, weights, resampled = resample_if_needed(weights, tc.ess_threshold, tc.resampling, self.rng)
                new_state = FilterState(
                    index,
                    [phis[a] for a in ancestors],
                    window,
                    v[ancestors],
                    weights,
                    ancestors,
                    state.flow,
                    estimate,
                    state.scale,
                    state.shape,
                    rotations[ancestors],
                    centres[ancestors],
                    boxes[ancestors],
                    evidence=state.evidence,
                    presmooth=state.presmooth,
                    explained=state.explained,
                    size=size,
                    motion=motion,
                    areas=areas[ancestors],
                    hidden=hidden,
                    slipped=slipped,
                )
        result = FrameResult(
            index=index,
            mask=estimate < 0,
            energy=e["total"],
            is_key=False,
            source=None,
            seconds=0.0,
            probability=window.paste(probability, image.shape, 0),
            extra={
                "ess": round(ess, 3),
                "modes": modes,
                "resampled": resampled,
                "evidence_weight": round(state.evidence, 4),
                "c_in": e["c_in"],
                "c_out": e["c_out"],
                "length": e["length"],
                "region_per_length": e["region"] / max(e["length"], 1.0),
                "window_px": int(frame.size),
                "unexplained_px": 0 if hold is None else int(hold.sum()),
                "hidden_share": round(hidden, 3),
                "shape_from_key": round(shape_from_key, 3),
            },
        )
        return new_state, result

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
    mode_tracking = False

    def make_basis(self):
        return AffineBasis()
