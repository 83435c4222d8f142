"""The ``lit`` frame mode: the object under a light that changed, the region means replaced by fields.

Under ``tracker.frame_modes`` with ``lit`` (:mod:`pfseg.tracking.jump`), the
region fields of :mod:`pfseg.levelset.illumination` are fitted once per
frame for the whole cloud, given the last estimate and pulled towards the
last frame's (:class:`~pfseg.tracking.illumination.Illumination`,
``illumination_fit: frame``).  A particle in ``lit`` is mode-tracked on the
frame seen through them (the object at 1, its surroundings at 0: a descent
direction); its cost, to be compared with the other modes', is the region
energy with the fields in place of the key's two means, on the frame's own
intensities with the key's potential scale (:func:`lit_on_window`): where
the fields fit noise, inside and outside come out alike and the region
gains nothing, where normalising by their difference would have amplified
the noise into a contrast.

The fields are fitted once per frame for the whole cloud, so their freedom
is the same for every particle: the mode's penalty is measured at the key
frame, where the outline is exact and nothing has changed: what the fields
gain there over the key's region means, per pixel of the window
(:func:`lit_key`), is what fitting them gains on a frame whose light did
not change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import Flow, sdf_from_mask
from ..levelset.energy import Explained, potential_scale, rho_array
from ..levelset.illumination import Fields
from .illumination import Illumination, KeyIllumination
from .occlusion import neutral_frame
from .presmooth import presmoothed


@dataclass(frozen=True)
class LitKey:
    """What a key frame fixes of the ``lit`` mode."""

    flow: Flow  # the key flow measured on the key frame seen through its fields (mode tracking's)
    explained: Explained | None  # energy.occlusion: the intensities that frame showed
    penalty_per_px: float  # the fields' gain over the region means at the key frame, per window pixel


@dataclass(frozen=True)
class LitFrame:
    """One step's lit frame on the step's window: what a ``lit`` particle is mode-tracked on and costs."""

    frame: np.ndarray  # (m, n) presmoothed, through the fields, held pixels neutral: mode tracking's
    flow: Flow
    edges: tuple | None
    hold: np.ndarray | None
    gain: np.ndarray  # (m, n) what a pixel gains inside rather than outside, under the fields (0 where held)
    outside: float  # the window's region energy with every pixel outside, under the fields, held pixels left out
    held: float  # what the held pixels cost with no contour under the fields: every mode pays its frame's
    penalty: float  # the lit mode's penalty on this window (the key's per pixel times the window's pixels)

    def cost(self, phi, seen: dict, w_region: float) -> float:
        """The image energy of a contour ``phi`` (m, n) under the fields, with the lit penalty.

        ``seen`` is the contour's :func:`~pfseg.levelset.energy` on the seen
        frame: its length and edge terms are kept, its region term (weight
        ``w_region``) replaced by the fields'.
        """
        region = self.outside - float(self.gain[np.asarray(phi) < 0].sum())
        return float(seen["total"] - w_region * seen["region"] + region + self.held + self.penalty)


def illumination_for_lit(ec) -> Illumination:
    """The cloud's illumination fit the ``lit`` mode sees frames through, from the ``energy`` config section."""
    return Illumination(ec.illumination_degree, ec.illumination_prior, ec.stats_band, "frame")


def field_costs(frame, a, b, flow: Flow):
    """(gain (m, n), outside (m, n)): each pixel's region cost under the fields ``a``, ``b`` in ``flow``'s units.

    ``flow`` holds the region means and spread whose potential scale and
    normaliser are used (the key's), so the costs compare with the region
    energy of :func:`pfseg.levelset.energy`.
    """
    if flow.fixed_means is None:
        raise ValueError("flow must have fixed region means (the step's flow)")
    c_in, c_out = flow.fixed_means
    scale, norm = potential_scale(flow, c_in, c_out, flow.fixed_spread)
    outside = rho_array(frame - b, flow.potential, scale) * flow.w_region / norm
    inside = rho_array(frame - a, flow.potential, scale) * flow.w_region / norm
    return outside - inside, outside


def lit_key(model: Illumination, image, lit: KeyIllumination, inside, seen_flow: Flow, lit_flow, sigma, window, motion):
    """The lit mode's key terms.

    ``image`` is the key frame before presmoothing, ``lit`` its fit
    (``Illumination.key``), ``inside`` the key region on ``window``,
    ``seen_flow`` the key's flow on its own frame (fixed means and spread),
    ``lit_flow`` the :class:`~pfseg.tracking.filter_step.KeyFlow` of the
    frame seen through the fields, ``sigma`` the key's presmoothing,
    ``motion`` how far (pixels) a step's fit assumes the object moved.
    """
    frame = np.ascontiguousarray(presmoothed(image, sigma)[window.slices], dtype=np.float64)
    # the fields as a step fits them (given an estimate, pulled to the last frame's, the uncertain margin left
    # out), here on the key frame given its own outline: their gain is what the fit takes from noise
    full = np.zeros(image.shape, bool)
    full[window.slices] = inside
    _, fields, _ = model.step(image, sdf_from_mask(full), lit.fields, lit.contrast, motion)
    a, b = (v[window.slices] for v in fields.values(model.basis(image.shape)))
    if seen_flow.fixed_means is None:
        raise ValueError("seen_flow must have fixed region means (the key's)")
    c_in, c_out = seen_flow.fixed_means

    def region(a, b):  # the key region's region energy on the window, under inside and outside means a, b
        gain, outside = field_costs(frame, a, b, seen_flow)
        return float(outside.sum() - gain[inside].sum())

    gained = region(np.full_like(frame, c_in), np.full_like(frame, c_out)) - region(a, b)
    return LitKey(lit_flow.flow, lit_flow.explained, max(gained, 0.0) / frame.size)


def lit_frame(model: Illumination, image, state, motion: float):
    """(the frame seen through its fields, presmoothed; the fields): refitted given the last estimate."""
    frame, fields, _ = model.step(image, state.memory.estimate, state.memory.fields, state.key.contrast, motion)
    return presmoothed(frame, state.key.presmooth), fields


def lit_on_window(model: Illumination, lit_image, fields: Fields, frame, flows: tuple, lit: LitKey, window, edges):
    """The step's :class:`LitFrame`.

    ``lit_image`` is the whole frame through ``fields`` (presmoothed),
    ``frame`` the presmoothed frame on ``window``, ``flows`` (the step's
    flow: the key's means and spread; the lit frame's flow), ``edges`` the
    lit frame's edge maps on the window or None.
    """
    seen_flow, lit_flow = flows
    through = np.ascontiguousarray(lit_image[window.slices], dtype=np.float64)
    through, hold = neutral_frame(through, lit_flow, lit.explained)
    a, b = (v[window.slices] for v in fields.values(model.basis(lit_image.shape)))
    gain, outside = field_costs(frame, a, b, seen_flow)
    held = 0.0
    if hold is not None:  # held pixels count for no contour and cost what they cost outside
        seen = hold == 0
        held = float(outside[~seen].sum())
        gain, outside = gain * seen, outside * seen
    penalty = lit.penalty_per_px * through.size
    return LitFrame(through, lit_flow, edges, hold, gain, float(outside.sum()), held, penalty)
