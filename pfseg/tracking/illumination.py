"""The illumination a particle tracker follows: region fields fitted each frame, the frame seen through them.

``energy.illumination: field``: at a key frame the inside and outside fields
(:mod:`pfseg.levelset.illumination`, 2-D Legendre polynomials on the whole
frame's coordinates) are fitted given the outline; at every later frame
they are fitted again given the last estimate, pulled towards the last
frame's fields (slow Gauss-Markov dynamics: a random walk whose ridge
weight is ``energy.illumination_prior`` pixels per coefficient), and the
particles see the frame normalised by them, the object at 1 and its
surroundings at 0.  Illumination changes slowly and, given a contour, its
likelihood is unimodal (a least-squares fit), so it is estimated, not
sampled: the mode-tracking half of PF-MT, once per frame for the cloud.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..levelset import sdf_from_mask
from ..levelset.energy import evidence_weight
from ..levelset.illumination import Fields, fit_fields, legendre_basis, normalised_by, normalised_frame

# besides the predicted motion, pixels this close to the last outline are of uncertain region (blur, deformation)
UNCERTAIN_PX = 2.0
# a step whose evidence the fading contrast scaled below this share is faded: from it on the whole frame is
# searched for the object and the later steps keep the inside field, until a search finds it (if it never
# does, the inside field stays the last one seen); not under css, whose proposals cannot jump to a detection
FADED = 0.5
# the uncertain margin leaves at least the inner half of the region's inscribed radius to fit the inside on
MAX_MARGIN_SHARE = 0.5


@lru_cache(maxsize=4)
def _basis(shape: tuple, degree: int) -> np.ndarray:
    return legendre_basis(shape, degree)


@dataclass(frozen=True)
class KeyIllumination:
    """What a key frame fixes of the illumination."""

    frame: np.ndarray  # (M, N) the key frame seen through its fields
    fields: Fields
    contrast: float  # mean |a - b| over the key region
    noise: float  # rms residual of the key frame about its fields (region and band), intensity units


@dataclass(frozen=True)
class Illumination:
    """How the tracker follows the illumination (``illumination_fit: frame``): basis degree, the dynamics'
    ridge weight, the outside band; the fields fitted once per frame for the whole cloud.

    The one object the tracker asks: the key frame's fit (:meth:`key`), each frame seen through its fields
    (:meth:`seen`), and the per-particle parts, which do nothing here and are
    :class:`~pfseg.tracking.particle_fields.PerParticle`'s (``particle``, ``sampled``).
    """

    degree: int
    prior_weight: float
    band: float
    fit: str = "frame"

    def basis(self, shape) -> np.ndarray:
        """(K, M, N) the Legendre basis of a frame of ``shape`` (cached)."""
        return _basis(tuple(shape), self.degree)

    def key(self, image, mask) -> KeyIllumination:
        """The key frame seen through its fields, fitted given the outline."""
        image = np.asarray(image, dtype=np.float64)
        basis = _basis(image.shape, self.degree)
        # the key outline is given, not predicted; the ridge towards its region means keeps the quadratic terms
        # of a small region (nearly collinear over it) from running wild outside it
        mask = np.asarray(mask, bool)
        phi = sdf_from_mask(mask)
        band = (phi >= 0) & (phi < self.band)  # the surroundings the outside field is fitted on
        means = Fields.constant(float(image[mask].mean()), float(image[band].mean()), basis.shape[0])
        fields = fit_fields(image, phi, basis, self.band, prior=means, prior_weight=self.prior_weight)
        a, b = fields.values(basis)
        contrast = float(np.mean(np.abs(a - b)[mask])) if mask.any() else 1.0
        residual = np.concatenate([(image - a)[mask], (image - b)[band]])
        noise = float(np.sqrt(np.mean(residual**2))) if residual.size else 0.0
        return KeyIllumination(normalised_frame(image, fields, basis, contrast), fields, contrast, noise)

    def step(self, image, estimate, last: Fields, contrast: float, motion: float = 0.0, keep_inside: bool = False):
        """(normalised frame, its fields, their contrast now): refitted given the last ``estimate``, pulled to ``last``.

        The contrast now is the fields' mean |a - b| over the estimate's inside (``contrast`` where it is empty).

        ``motion`` (pixels) is how far the object may have moved since: the
        pixels that close to the last outline are left out of the fit.
        With ``keep_inside`` the inside field stays ``last``'s: after a
        faded frame the estimate may be stale, and its inside background.
        """
        image = np.asarray(image, dtype=np.float64)
        basis = _basis(image.shape, self.degree)
        # a true distance (the estimate is clamped at the level sets' reach), and never a margin that leaves no inside
        phi = sdf_from_mask(np.asarray(estimate) < 0)
        margin = min(motion + UNCERTAIN_PX, MAX_MARGIN_SHARE * max(-float(phi.min()), 0.0))
        fields = fit_fields(image, phi, basis, self.band, prior=last, prior_weight=self.prior_weight, margin=margin)
        if keep_inside:
            fields = Fields(np.array(last.inside), fields.outside)
        a, b = fields.values(basis)
        inside = phi < 0
        now = float(np.mean(np.abs(a - b)[inside])) if inside.any() else contrast
        return normalised_by(image, a, b, contrast), fields, now

    def seen(self, image, state, translation: slice, config):
        """(normalised frame, its fields, the state this step reads) for one filter step.

        Where the fields' contrast at the last estimate has faded below the key
        frame's (a contrast that reverses passes through zero), the frame says
        less: with ``energy.evidence: measured`` the step reads the state with
        the evidence weight of the key frame's contrast-to-noise ratio scaled by
        that fade (the same function the key frame's weight comes from), and the
        image energy's weights scaled alike, so the contour follows its prior
        there instead of the normalised frame's amplified noise.
        """
        tc = config.tracker
        motion = predicted_motion(state, translation, tc.ar_coef, tc.translation_noise)
        image, fields, now = self.step(
            image,
            state.memory.estimate,
            state.memory.fields,
            state.key.contrast,
            motion,
            keep_inside=state.memory.faded,
        )
        if config.energy.evidence != "measured" or now >= state.key.contrast:
            return image, fields, state
        weight = evidence_weight(state.key.cnr * now / max(state.key.contrast, 1e-12))
        fade = min(1.0, weight / max(state.key.evidence, 1e-12))
        if fade >= 1.0:
            return image, fields, state
        f = state.key.flow
        flow = replace(f, w_region=f.w_region * fade, mu=f.mu * fade, w_edge=f.w_edge * fade)
        # once faded, the inside field stays and the frame is searched until the object is found again
        faded = state.memory.faded or (fade < FADED and config.tracker.proposal != "css")
        key = replace(state.key, evidence=state.key.evidence * fade, flow=flow)
        return image, fields, replace(state, key=key, memory=replace(state.memory, faded=faded))

    # the per-particle parts (pfseg.tracking.particle_fields.PerParticle): none when the cloud shares the fields

    def key_fields(self, lit: KeyIllumination | None, n: int):
        """(n, 2K) every particle's fields at a key frame, or None: the cloud shares the frame's fields."""
        return None

    def work(self, state, parents, raw, seen, hold, window, rng):
        """(ParticleFields, predicted (N, 2K)) for a step's particles, or (None, None): the cloud's fields only."""
        return None, None

    def carried(self, tracked, W):
        """((N, 2K) the tracked particles' fields, their weighted mean), or (None, None) when they carry none."""
        return None, None


def predicted_motion(state, translation: slice, ar_coef: float, translation_noise: float) -> float:
    """How far (pixels) the object may have moved since the last frame: the cloud's weighted mean velocity
    carried by the dynamics, plus twice their translation noise."""
    drift = float(np.hypot(*(state.cloud.weights.W @ state.cloud.v[:, translation]))) * abs(ar_coef)
    return drift + 2.0 * translation_noise
