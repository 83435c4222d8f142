"""What a key frame fixes of the image, and the intermediate results of a filter step (propose, estimate).

:func:`key_flow` is what :meth:`~pfseg.tracking.particle.ParticleTracker.start`
takes from a key frame; :class:`Proposal` is what step 1 (propose) hands on,
:class:`Estimate` what step 4 (estimate) found; :func:`step_result` the
frame's report. The state a step moves from frame to frame is
:class:`~pfseg.tracking.filter_state.FilterState`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..levelset import Flow, energy, region_stats, sdf_from_mask
from ..levelset.energy import UNEXPLAINED_REACH, Explained, evidence, evidence_weight, explained_range
from ..levelset.illumination import Fields
from .filter_state import FilterState
from .frame_result import FrameResult
from .jump import ABSENT, ABSENT_SHARE, MODES, ModeLevels, Posterior
from .motion import Persistence
from .occlusion import held_share, remembered_size
from .particle_work import FrameWork
from .presmooth import presmooth_sigma, presmoothed
from .region_measures import centroid, symmetric_difference
from .single import fixed_flow
from .window import Window


@dataclass(frozen=True)
class KeyFlow:
    """What a key frame fixes of the image for its run."""

    flow: Flow  # the level-set flow: region means fixed at the key frame when configured, evidence-weighted
    weight: float  # the evidence weight of the image energy (energy.evidence)
    cnr: float  # the smoothed contrast-to-noise ratio it comes from
    presmooth: float  # Gaussian std (pixels) of the frames the particles see
    explained: Explained | None  # energy.occlusion: the intensities the key frame showed (None: off)


def key_flow(base_flow, ec, image, mask) -> KeyFlow:
    """What a key frame fixes of the image, from the run's flow and the ``energy`` config section ``ec``.

    ``image`` is the key frame before presmoothing.
    """
    cnr = evidence(image, mask, ec.stats_band)
    sigma = presmooth_sigma(mask, ec.presmooth)
    image = presmoothed(image, sigma)
    explained = None
    if ec.occlusion == "neutral":
        # a key region thinner than the smoothing has its inside pulled towards the outside: its own pixels
        # lie past it
        beyond_inside = -float(sdf_from_mask(mask).min()) >= UNEXPLAINED_REACH
        explained = explained_range(image, mask, ec.stats_band, beyond_inside)
    flow = base_flow
    if flow.stats == "fixed":
        flow = fixed_flow(flow, image, mask, ec.stats_band)
    # where the image says little, its energy counts little against the prior (dynamics, shape memory)
    w = evidence_weight(cnr) if ec.evidence == "measured" else 1.0
    flow = replace(flow, w_region=flow.w_region * w, mu=flow.mu * w, w_edge=flow.w_edge * w)
    return KeyFlow(flow, w, cnr, sigma, explained)


def key_mode_costs(frame, phi, flow: Flow, edges=None) -> tuple[float, float]:
    """(image energy per pixel, margin over no contour) of the key contour ``phi`` on its window ``frame``.

    What the frame modes measure their flat ``outlier`` level from
    (:class:`~pfseg.tracking.jump.ModeLevels`): how much a frame the key's
    model explains costs, and how much the object lowers it.
    """
    means = region_stats(frame, phi, flow)
    box = (0, frame.shape[0], 0, frame.shape[1])
    seen = energy(frame, phi, flow, means=means, edges=edges, window=box)["total"]
    empty = energy(frame, np.ones(frame.shape), flow, means=means, edges=edges, window=box)["total"]
    return float(seen / frame.size), float(max(empty - seen, 0.0))


def mode_levels(frame, flow: Flow, edges, hold, state, lit=None) -> ModeLevels:
    """This step's ``absent`` and ``outlier`` costs on its window (``state`` the :class:`FilterState` it moves from).

    ``absent``: the window's region energy with no contour; where the lit
    mode is on (``lit`` its :class:`~pfseg.tracking.lit.LitFrame`), the
    lower of that and the same under the outside field with the lit
    penalty: a frame with no object may be under a light that changed too,
    and fields fitted to its background are no evidence of an object.
    ``outlier``: what the frames so far cost per pixel at their best
    (:func:`typical_cost`), over the window's pixels, plus the key's
    margin.  Pixels ``hold`` marks cost what they cost with no contour, in
    every mode (:class:`~pfseg.tracking.jump.ModeLevels`).
    """
    box = (0, frame.shape[0], 0, frame.shape[1])
    empty = np.ones(frame.shape)
    absent = energy(frame, empty, flow, edges=edges, window=box, hold=hold)["total"]
    held = 0.0 if hold is None else max(energy(frame, empty, flow, edges=edges, window=box)["total"] - absent, 0.0)
    absent += held
    if lit is not None:
        absent = min(absent, lit.outside + lit.held + lit.penalty)
    outlier = state.memory.cost_per_px * frame.size + state.key.margin
    return ModeLevels(absent=float(absent), outlier=float(outlier), held=float(held))


# the outlier level follows what the frames cost: each frame explained by a model moves it half way
TYPICAL_WEIGHT = 0.5


def typical_cost(last: float, best: float, window_px: int) -> float:
    """The outlier level's cost per pixel after a frame whose best particle cost ``best`` on a ``window_px``-pixel window.

    It moves :data:`TYPICAL_WEIGHT` of the way to the frame's, outlier frames
    included: a frame is an outlier when it costs more than the frames
    before it by more than the object's evidence, and clutter or an
    occluder that stays in the window is what the frames cost from then on.
    """
    if not np.isfinite(best) or window_px <= 0:
        return last
    return (1.0 - TYPICAL_WEIGHT) * last + TYPICAL_WEIGHT * best / window_px


# islands and holes below this share of the key region's area (and at least MIN_SPECK_PX) are noise
SPECK_SHARE = 0.005
MIN_SPECK_PX = 3.0


@dataclass(frozen=True)
class SeenFrame:
    """The frame as a step's particles see it."""

    frame: np.ndarray  # presmoothed (through the cloud's fields under energy.illumination: field)
    raw: np.ndarray | None  # presmoothed before the cloud's normalisation, when each particle has its own fields
    fields: Fields | None  # the frame's illumination fields (energy.illumination: field, or the lit mode's)
    state: FilterState  # the state the step reads: its evidence faded with the fields
    lit: np.ndarray | None = None  # the lit frame mode: presmoothed, through the cloud's fields; or None


@dataclass
class Proposal:
    """What step 1 (propose) hands on: the drawn and the moved states, the parents, the frame's shared work."""

    v: np.ndarray  # (N, d) states drawn from the dynamics (or the css mixture)
    moved: np.ndarray  # (N, d) the same with the re-detected particles' jump
    parents: np.ndarray  # (N,) the particle of the last state each one was moved from
    sources: np.ndarray | None  # css: the last frame's mode each draw came from; None for the prior
    redetected: np.ndarray | None  # the particles sent to a detection, or None
    hidden_on: bool  # the search ran because an occluder hides the object (not after a slip)
    work: FrameWork
    sampled: list  # N moved level sets on the window
    predicted: np.ndarray | None = None  # (N, 2K) the fields the dynamics carry to each particle, if its own
    levels: ModeLevels | None = None  # tracker.frame_modes: the absent and outlier costs (None: seen alone)
    posterior: Posterior | None = None  # the particles' mode posteriors, set when they are reweighed
    best_cost: float = float("inf")  # the lowest seen or lit cost of the step's particles, set with them


@dataclass
class Estimate:
    """What step 4 (estimate) found: the estimate, the states the next step carries on, and what it measured."""

    v: np.ndarray
    drawn: np.ndarray  # (N, 2) the drawn translations (kept by re-detected particles behind an occluder)
    areas: np.ndarray
    centres: np.ndarray
    rotations: np.ndarray
    energy: dict
    estimate: np.ndarray
    probability: np.ndarray
    modes: int
    hidden: float
    size: float
    motion: Persistence
    shape_from_key: float
    slipped: bool
    frame_modes: np.ndarray | None = None  # (M,) the frame's share of each frame mode (tracker.frame_modes) or None


def after_estimate(state: FilterState, est_phi, estimate, window: Window, hold, rotation: float):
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
    size = remembered_size(state.memory.size, area, hidden)
    centre = centroid(est_phi)
    motion = state.memory.motion.updated(None if centre is None else centre + window.origin, hidden, area)
    carried, _ = state.key.shape.carried(est_phi, rotation, window)
    shape_from_key = symmetric_difference(est_phi, carried) / area if carried is not None and area else 1.0
    return hidden, size, motion, shape_from_key


def step_result(index: int, frame_shape, p: Proposal, est: Estimate, ess: float, resampled: bool) -> FrameResult:
    """The :class:`~pfseg.tracking.frame_result.FrameResult` of a filter step: the estimate's mask and the report's numbers."""
    e, hold = est.energy, p.work.hold
    mask, probability = est.estimate < 0, p.work.window.paste(est.probability, frame_shape, 0)
    if est.frame_modes is not None and est.frame_modes[ABSENT] > ABSENT_SHARE:
        # the frame shows no object: its estimate is nothing (the cloud still carries where it would be)
        mask, probability = np.zeros_like(mask), np.zeros_like(probability)
    result = FrameResult(
        index=index,
        mask=mask,
        energy=e["total"],
        is_key=False,
        probability=probability,
        extra={
            "ess": round(ess, 3),
            "modes": est.modes,
            "resampled": resampled,
            "evidence_weight": round(p.work.state.key.evidence, 4),
            "c_in": e["c_in"],
            "c_out": e["c_out"],
            "length": e["length"],
            "region_per_length": e["region"] / max(e["length"], 1.0),
            "window_px": int(p.work.frame.size),
            "unexplained_px": 0 if hold is None else int(hold.sum()),
            "hidden_share": round(est.hidden, 3),
            "shape_from_key": round(est.shape_from_key, 3),
        },
    )
    if est.frame_modes is not None:
        result.extra["frame_modes"] = {m: round(float(x), 4) for m, x in zip(MODES, est.frame_modes)}
    return result
