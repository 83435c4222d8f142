"""The state a particle filter step moves from frame to frame, in its four kinds.

:class:`FilterState` is what :meth:`~pfseg.tracking.particle.ParticleTracker.step`
reads and returns: what the key frame fixed for its run (:class:`KeyTerms`:
the flow, the likelihood's scale, the shape memory, the evidence weight),
the particles (:class:`Cloud`), what the estimates so far taught the next
step (:class:`Memory`: the last estimate, the believed size, the motion's
persistence, the occluder's share, the fitted fields) and, under ``proposal:
css``, the posterior's modes (:class:`CssMixture`).  A step builds a new
cloud and memory and carries the key terms as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import Flow
from ..levelset.energy import Explained
from ..levelset.illumination import Fields
from ..smc import Weights
from ..smc.css import GaussianMixture
from .lit import LitKey
from .motion import Persistence
from .shape import ShapeMemory
from .window import Window


@dataclass(frozen=True)
class KeyTerms:
    """What the key frame fixed for its run (a step whose fields faded reads a copy with less evidence)."""

    flow: Flow  # the key frame's flow (fixed means when configured), its weights scaled by the evidence
    scale: float  # sigma_obs^2: the energy scale of the likelihood
    shape: ShapeMemory  # the key frame's shape, carried to each particle's pose
    evidence: float = 1.0  # weight of the image energy, measured at the key frame (energy.evidence)
    presmooth: float = 0.0  # Gaussian std (pixels) of the frames the particles see
    explained: Explained | None = None  # energy.occlusion: the intensities the key frame showed (None: off)
    cnr: float = 0.0  # the key frame's smoothed contrast-to-noise ratio (energy.evidence)
    contrast: float = 1.0  # energy.illumination: field: the key frame's |a - b| at the region
    noise: float = 0.0  # energy.illumination: field: the key frame's rms residual about its fields
    margin: float = 0.0  # frame modes: how much lower that energy is than with no contour (the object's evidence)
    lit: LitKey | None = None  # the lit frame mode's key terms (pfseg.tracking.lit), or None


@dataclass
class Cloud:
    """The particles: their level sets on a window of the frame, their states, weights and where they are."""

    phis: list  # N signed distances of the current particles, on ``window``
    window: Window  # the part of the frame the particles' level sets cover
    v: np.ndarray  # (N, d) effective-basis velocities
    weights: Weights
    ancestors: np.ndarray  # (N,) index in the stored previous frame each particle descends from
    rotations: np.ndarray  # (N,) rotation of each particle's pose relative to the key frame
    centres: np.ndarray  # (N, 2) centroid of each particle's region, in frame coordinates
    boxes: np.ndarray  # (N, 4) bounding box (r0, r1, c0, c1) of each particle's region, in frame coordinates
    areas: np.ndarray  # (N,) each particle's region in pixels
    particle_fields: np.ndarray | None = None  # illumination_fit particle/sampled: (N, 2K) each particle's fields
    frame_modes: np.ndarray | None = None  # tracker.frame_modes: (N,) each particle's mode (pfseg.tracking.jump)


@dataclass
class Memory:
    """What the estimates so far taught the next step."""

    estimate: np.ndarray  # (M, N) signed distance of the last estimate, on the whole frame
    size: float  # the area the object is believed to have: the estimates' where the image showed them
    motion: Persistence  # how far a translation velocity carries, measured from the estimates
    hidden: float = 0.0  # share of the estimate's outline an occluder hid
    slipped: bool = False  # the estimate shrank suddenly and lost the key's shape: the cloud may have lost it
    fields: Fields | None = None  # energy.illumination: field: the region fields of the last frame
    faded: bool = False  # energy.illumination: field: the fields' contrast faded the last step's evidence
    lit: bool = False  # frame modes: the lit mode explained more of the last frame than seen did
    cost_per_px: float = 0.0  # frame modes: what the frames so far cost per pixel at their best (outlier's level)


@dataclass(frozen=True)
class CssMixture:
    """proposal: css: the posterior's modes over the next step's basis state, and the particle each one is."""

    mixture: GaussianMixture
    reps: np.ndarray  # the particle (index into the cloud's phis) each mode's contour is


@dataclass
class FilterState:
    """What a filter step reads and hands on: the frame, the key terms, the cloud, the memory, css's modes."""

    index: int  # the frame these particles belong to
    key: KeyTerms
    cloud: Cloud
    memory: Memory
    css: CssMixture | None = None
