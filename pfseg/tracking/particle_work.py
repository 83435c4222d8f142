"""One particle's work in a filter step: mode tracking and the cost, run in a worker thread.

The tracker (:mod:`pfseg.tracking.particle`) makes every random draw and
every copy that holds the GIL in the calling thread, then hands each
particle's sampled level set to :func:`track_particle` with the frame's
:class:`FrameWork`; what comes back is a :class:`TrackedParticle`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..levelset import Flow, energy, evolve, kernels, reinitialise
from .filter_state import FilterState
from .lit import LitFrame
from .moved import drop_unsupported
from .particle_fields import ParticleFields
from .region_measures import centroid, particle_polygons, symmetric_difference
from .window import Window


@dataclass(frozen=True)
class ModeTracking:
    """The numbers of mode tracking and of the cost's prior terms (from ``tracker`` and ``levelset``)."""

    enabled: bool  # the method mode-tracks (Condensation does not)
    iterations: int  # tracker.mt_iterations
    residual_var: float  # tracker.residual_var: Delta_r, the residual prior's variance per pixel of reach
    shape_weight: float  # tracker.shape_weight: lambda of the shape memory
    reach: float  # how far the level sets extend (pixels)
    band_width: float
    dt: float
    reinit_every: int
    scheme: str  # levelset.scheme
    # css: the sample is a starting point only: no pull towards it, and steps until the region settles
    # (at most ``iterations``), so samples in one basin reach one minimum
    to_convergence: bool = False


def mode_tracking_settings(config, enabled: bool) -> ModeTracking:
    """Mode tracking's numbers from a config's ``tracker`` and ``levelset`` (the filter's and the smoother's moves).

    ``enabled`` is the method's own (Condensation does not mode-track)."""
    tc, ls = config.tracker, config.levelset
    reach = max(ls.band_width, config.energy.stats_band + 1.0)
    return ModeTracking(
        enabled, tc.mt_iterations, tc.residual_var, tc.shape_weight, reach, ls.band_width, ls.dt, ls.reinit_every,
        ls.scheme,
    )  # fmt: skip


# mode tracking to convergence: checked every reinitialisation (levelset.reinit_every steps); settled when
# fewer pixels than CONVERGED_SHARE of the region (and at least CONVERGED_MIN_PX) changed side since the last
CONVERGED_SHARE = 0.002
CONVERGED_MIN_PX = 2


@dataclass(frozen=True)
class FrameWork:
    """What every particle of one step shares: the frame on the step's window and the priors' inputs.

    ``hold`` marks the pixels an occluder hides (or None); ``prior`` is
    (believed size, hidden share of the last estimate's outline);
    ``last_estimate`` the last estimate on the window where the evidence
    weight is below 1 (else None); ``speck_area`` the islands and holes
    below which a contour's parts are noise.
    """

    frame: np.ndarray
    flow: Flow
    edges: tuple | None
    window: Window
    state: FilterState  # the particles are moved from
    speck_area: float
    last_estimate: np.ndarray | None = None
    hold: np.ndarray | None = None
    prior: tuple = (None, 0.0)
    fields: ParticleFields | None = None  # illumination_fit particle/sampled: each particle's own fields
    frame_modes: bool = False  # tracker.frame_modes: also measure the prior terms of the contour as carried
    lit: LitFrame | None = None  # the lit frame mode's frame on the window (pfseg.tracking.lit), or None


@dataclass(frozen=True)
class TrackedParticle:
    """A particle after mode tracking: its level set (on the window), pose rotation, centroid, cost, polygons, box.

    ``centre`` is in window coordinates, None for an empty region; ``box``
    (r0, r1, c0, c1) in frame coordinates, all zeros for an empty region.
    """

    phi: np.ndarray
    rotation: float
    centre: np.ndarray | None
    cost: float
    polygons: list
    box: tuple
    fields: np.ndarray | None = None  # (2K,) its region fields (illumination_fit particle/sampled)
    carried_cost: float = 0.0  # frame modes: the prior terms of the sampled contour (absent, outlier keep it)
    lit_cost: float = float("inf")  # frame modes: the cost on the lit frame, with its penalty (inf: no lit frame)


def track_particle(work: FrameWork, mt: ModeTracking, parent: int, sampled: np.ndarray, predicted=None, lit=False):
    """Mode-track a particle from its sampled level set and measure its cost (a :class:`TrackedParticle`).

    ``parent`` is the index in ``work.state`` of the particle it was moved
    from; ``predicted`` (2K,) the fields the dynamics carried to it when
    each particle has its own (``work.fields``): it then sees the frame
    through them, refitted given its contour before and after mode
    tracking under PF-MT (:mod:`pfseg.tracking.particle_fields`).

    The key shape is carried to the sampled contour's pose; a few
    narrow-band steps go towards the data, the sampled contour and the
    carried shape (two quadratic pulls make one, towards their weighted
    mean); then ``E + d^2(C, C_hat) + lambda d^2(C, T C_key)``, the d^2
    terms as areas of symmetric difference, in the pixel units of the
    region energy, so a local leak or cut costs what it gains (a
    band-averaged SDF gap would dilute it).  The region energy is summed
    over the whole window: every particle's, so they compare fairly (a
    band sum favours shorter contours).  ``work.last_estimate`` adds
    ``(1 - evidence) d^2(C, C_prev)``: with little evidence the particles'
    weights are flat, and a cloud free in pose wandered off.

    Under the frame modes (:mod:`pfseg.tracking.jump`) a particle whose
    last mode was ``lit`` is mode-tracked on ``work.lit``'s frame; every
    particle's cost is then measured on both frames (``cost``, ``lit_cost``).
    """
    state, hold, prior = work.state, work.hold, work.prior
    rotation, shape_phi, carried = state.cloud.rotations[parent], sampled, None
    if mt.shape_weight > 0:
        carried, rotation = state.key.shape.carried(sampled, rotation, work.window, *prior)
        shape_phi = sampled if carried is None else carried
    seen, seen_hold = work, work.hold
    if lit and work.lit is not None:  # explained last by the light that changed: mode-tracked on its frame
        work = replace(work, frame=work.lit.frame, flow=work.lit.flow, edges=work.lit.edges, hold=work.lit.hold)
        hold = work.hold  # and its prior terms read what that frame hides
    phi, own, theta = sampled, work.fields, None
    if own is not None:
        theta, frame = own.seen_through(sampled, predicted)
        seen = work = replace(work, frame=frame)
    if mt.enabled and mt.iterations > 0:
        phi = _mode_tracked(work, mt, sampled, shape_phi, rotation)
        if own is not None and own.fit:
            theta, frame = own.seen_through(phi, predicted)
            seen = work = replace(work, frame=frame)
    window_box = (0, work.frame.shape[0], 0, work.frame.shape[1])
    # the seen cost reads what the seen frame hides, whichever frame the particle was tracked on: the absent
    # level it is compared with reads the same
    e = energy(seen.frame, phi, seen.flow, edges=seen.edges, window=window_box, hold=seen_hold)
    cost = e["total"]
    lit_cost = float("inf") if seen.lit is None else seen.lit.cost(phi, e, seen.flow.w_region)
    if own is not None:
        cost += own.change_cost(theta, predicted)
    image_cost = cost
    residual = symmetric_difference(phi, sampled, hold) if mt.enabled and not mt.to_convergence else 0.0
    cost = _with_prior_terms(cost + residual, work, mt, phi, shape_phi, carried is None)
    lit_cost += cost - image_cost  # the same prior terms: they belong to the contour, whichever frame explains it
    # the residual is what the particle's proposal cost, paid whichever mode explains its frame: the modes
    # compete on what the frame says and on how like the key their contours are
    carried_cost = (
        _with_prior_terms(residual, seen, mt, sampled, shape_phi, carried is None) if seen.frame_modes else 0.0
    )
    polygons = particle_polygons(phi, work.window.origin)
    return TrackedParticle(
        phi, float(rotation), centroid(phi), float(cost), polygons, _frame_box(phi, work.window), theta,
        carried_cost, float(lit_cost),
    )  # fmt: skip


def _with_prior_terms(cost: float, work: FrameWork, mt: ModeTracking, phi, shape_phi, gone: bool) -> float:
    """``cost`` plus the step-3 prior terms of ``phi`` other than the residual: shape memory, last estimate.

    ``gone``: the region left nothing to carry the key shape to; ``work.hold``
    the pixels those terms leave out.
    """
    if mt.shape_weight > 0:
        # a region gone (nothing to carry the key shape to) differs from the key shape by all of it, at the
        # size the object was believed to have: left free, an empty particle cost less than one that had
        # to move to the object
        lost = mt.shape_weight * work.state.memory.size if gone else 0.0
        cost += mt.shape_weight * symmetric_difference(phi, shape_phi, work.hold) + lost
    if work.last_estimate is not None:
        # the part of the prior the image cannot outweigh where it says little: stay near the last estimate
        cost += (1.0 - work.state.key.evidence) * symmetric_difference(phi, work.last_estimate)
    return float(cost)


def _frame_box(phi, window: Window) -> tuple:
    """(r0, r1, c0, c1) of ``phi``'s region in frame coordinates; all zeros for an empty region."""
    r0, r1, c0, c1 = kernels.region_box(phi)
    return (r0 + window.r0, r1 + window.r0, c0 + window.c0, c1 + window.c0) if r1 > r0 else (0, 0, 0, 0)


def carried_particle(phi: np.ndarray, rotation: float, window: Window, shows: bool) -> TrackedParticle:
    """A particle whose frame a mode other than ``seen`` explains: its contour the dynamics' (``phi``), not tracked.

    ``shows``: whether the frame shows its contour (``outlier``) or nothing
    (``absent``: no polygons, so the history and the smoother read an empty
    frame); its level set is still the one carried on.
    """
    polygons = particle_polygons(phi, window.origin) if shows else []
    return TrackedParticle(phi, float(rotation), centroid(phi), 0.0, polygons, _frame_box(phi, window))


def pulled_evolution(mt: ModeTracking, sampled, shape_phi, frame, flow, edges, hold, speck_area):
    """Mode tracking's level-set steps: from ``sampled`` towards the data and the pull of the sampled and carried shapes.

    ``shape_phi`` is the key shape carried to the sampled contour's pose
    (``sampled`` itself when there is none); two quadratic pulls make one,
    towards their weighted mean.  Under ``mt.to_convergence`` only the
    carried shape pulls.  The filter and the smoother's moves both
    mode-track with it.
    """
    return _evolution(mt, sampled, shape_phi, frame, flow, edges, hold, speck_area, mt.iterations, 0.0)[0]


def converged_evolution(mt: ModeTracking, sampled, shape_phi, frame, flow, edges, hold, speck_area):
    """:func:`pulled_evolution` until the region settles, at most ``mt.iterations`` steps; (phi, steps run).

    Settled: fewer than ``max(CONVERGED_MIN_PX, CONVERGED_SHARE * area)``
    pixels changed side over the last ``mt.reinit_every`` steps.  The narrow
    band checks inside its one compiled call (chunks of separate calls cost
    2.3x as much on a 128 x 128 window, measured); the sparse field, which
    has no such check, runs chunks of that many steps.
    """
    args = (mt, sampled, shape_phi, frame, flow, edges, hold, speck_area)
    if mt.scheme == "narrow":
        return _evolution(*args, mt.iterations, CONVERGED_SHARE)
    phi, done = sampled, 0
    while done < mt.iterations:
        n = min(mt.reinit_every, mt.iterations - done)
        nxt = _evolution(mt, phi, *args[2:], n, 0.0)[0]
        done += n
        changed = kernels.sign_differences(np.ascontiguousarray(nxt), np.ascontiguousarray(phi))
        phi = nxt
        if changed < max(CONVERGED_MIN_PX, CONVERGED_SHARE * np.count_nonzero(phi < 0)):
            break
    return phi, done


def _evolution(mt, sampled, shape_phi, frame, flow, edges, hold, speck_area, iterations, settle_share):
    """(phi, steps run) of mode tracking's evolution from ``sampled``; ``settle_share`` > 0 stops once settled."""
    pull = 1.0 / (mt.residual_var * mt.reach)
    if mt.to_convergence:
        anchor, weight = shape_phi, pull * mt.shape_weight
    else:
        # (sampled + w shape_phi) / (1 + w) in one window-sized array, not three (NumPy holds the GIL meanwhile)
        anchor = np.multiply(shape_phi, mt.shape_weight)
        anchor += sampled
        anchor /= 1.0 + mt.shape_weight
        weight = pull * (1.0 + mt.shape_weight)
    return evolve(
        sampled,
        frame,
        flow,
        iterations,
        band_width=mt.band_width,
        dt=mt.dt,
        reinit_every=mt.reinit_every,
        edges=edges,
        anchor=anchor,
        anchor_weight=weight,
        reinit_start=False,
        speck_area=speck_area,
        hold=hold,
        scheme=mt.scheme,
        settle_share=settle_share,
        settle_min_px=CONVERGED_MIN_PX,
        return_steps=True,
    )


def _mode_tracked(work: FrameWork, mt: ModeTracking, sampled, shape_phi, rotation):
    """A few narrow-band steps from ``sampled`` towards the data and the pull of the sampled and carried shapes."""
    hold, prior = work.hold, work.prior
    if mt.to_convergence:
        # css descends the cost it weighs: the shape memory and, where the evidence is weak, the last estimate
        # (its (1 - evidence) d^2 term) pull as their cost terms weigh them
        pulled, anchor = _static_priors(mt, work, shape_phi)
        phi = converged_evolution(pulled, sampled, anchor, work.frame, work.flow, work.edges, hold, work.speck_area)[0]
    else:
        phi = pulled_evolution(mt, sampled, shape_phi, work.frame, work.flow, work.edges, hold, work.speck_area)
    if hold is not None and prior[1] > 0 and mt.shape_weight > 0:
        # the hidden part is where the seen part says the object is: the key shape fitted to what is seen
        fitted = work.state.key.shape.fitted_to_seen(phi, hold, rotation, work.window, *prior)
        if fitted is not None:
            phi = reinitialise(np.where(hold > 0, fitted, phi), mt.reach)
    return drop_unsupported(phi, sampled, mt.reach)


def _static_priors(mt: ModeTracking, work: FrameWork, shape_phi):
    """(mode tracking, anchor) whose one pull is the shape memory's and the last estimate's together.

    Two quadratic pulls make one towards their weighted mean: weights
    ``shape_weight`` and ``1 - evidence`` (the last estimate, where
    ``work.last_estimate`` is given), as in the cost.
    """
    if work.last_estimate is None:
        return mt, shape_phi
    shape_w, last_w = mt.shape_weight, 1.0 - work.state.key.evidence
    if shape_w + last_w <= 0:
        return mt, shape_phi
    anchor = (shape_w * shape_phi + last_w * work.last_estimate) / (shape_w + last_w)
    return replace(mt, shape_weight=shape_w + last_w), anchor
