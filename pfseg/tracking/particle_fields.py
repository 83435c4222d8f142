"""Each particle's own illumination: PF-MT over the region fields, or the full-dimension PF that samples them.

``energy.illumination_fit`` chooses how the region fields of
:mod:`pfseg.levelset.illumination` are estimated:

- ``frame``: once per frame for the whole cloud, given the last estimate
  (:mod:`pfseg.tracking.illumination`); every particle sees the same
  normalised frame.
- ``particle`` (PF-MT over the fields, as Kale et al. track illumination):
  every particle carries its own fields.  Given its sampled contour they
  are refitted in closed form, pulled towards its parent's (the ridge of
  the Gauss-Markov random walk); the contour is mode-tracked on the frame
  seen through them; they are refitted given the mode-tracked contour;
  and the particle's cost gains the random walk's term for the change,
  ``lambda |theta - theta_parent|^2 / c^2`` (``lambda`` =
  ``illumination_prior``, ``c`` the key contrast), the same units as the
  region energy so the weight is tempered like the likelihood.
- ``sampled`` (the full-dimension particle filter the sources compare
  PF-MT with): the fields are drawn from the random walk with the rest of
  each particle's state, ``theta = theta_parent + n``,
  ``n ~ N(0, (sigma / sqrt(lambda))^2)`` per coefficient, where ``sigma`` is
  the key frame's rms residual about its fields: the noise the ridge
  weight stands for.  They are only weighted, never fitted.

The cloud's fit of ``frame`` still runs under the other two: the occluder
test, the re-detection and the estimate's energy read the cloud's
normalised frame, and held pixels stay what it shows there (neutral).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PfsegError
from ..levelset.illumination import Fields, fit_fields, normalised_by
from .illumination import UNCERTAIN_PX

PER_PARTICLE = ("particle", "sampled")


@dataclass(frozen=True)
class ParticleFields:
    """What every particle's illumination needs of one step, on the step's window.

    ``raw`` (m, n) is the presmoothed frame before normalisation, ``seen``
    the cloud's normalised frame (its values stay where ``hold`` marks an
    occluder), ``basis`` (K, m, n) the frame's Legendre basis on the window.
    """

    fit: bool  # refit each particle's fields given its contour (PF-MT); else use the drawn ones
    raw: np.ndarray
    seen: np.ndarray
    hold: np.ndarray | None
    basis: np.ndarray
    prior_weight: float  # lambda: the random walk's ridge weight, pixels per coefficient
    band: float  # the outside field is fitted this close to the contour
    contrast: float  # the key frame's mean |a - b|

    def seen_through(self, phi, predicted):
        """(fields (2K,), the frame through them (m, n)) of a particle with contour ``phi`` (m, n).

        ``predicted`` (2K,) are the fields the dynamics carried to the
        particle (its parent's, plus the drawn noise when sampled).
        """
        K = self.basis.shape[0]
        fields = Fields(predicted[:K], predicted[K:])
        if self.fit:
            # a particle's level set reaches only ``reach`` pixels: beyond the margin, the outside field is
            # fitted on the whole window's background, not on the cloud fit's band (as measured in the benchmarks)
            fields = fit_fields(self.raw, phi, self.basis, self.band, fields, self.prior_weight, UNCERTAIN_PX)
        a, b = fields.values(self.basis)
        frame = normalised_by(self.raw, a, b, self.contrast)
        if self.hold is not None:
            frame = np.where(self.hold > 0, self.seen, frame)
        return fields.as_vector(), frame

    def change_cost(self, theta, predicted) -> float:
        """The random walk's cost of moving the fields from ``predicted`` to ``theta``, in region-energy pixels.

        0 when the fields were drawn (the proposal is the random walk itself).
        """
        if not self.fit:
            return 0.0
        d = np.asarray(theta, dtype=float) - np.asarray(predicted, dtype=float)
        return float(self.prior_weight * np.dot(d, d) / max(self.contrast**2, 1e-12))


def key_particle_fields(illumination, lit, n: int):
    """(n, 2K) every particle's fields at a key frame (the key fit), or None when the fields are the cloud's."""
    if illumination is None or lit is None or illumination.fit not in PER_PARTICLE:
        return None
    return np.tile(lit.fields.as_vector(), (n, 1))


def check_sampled(illumination) -> None:
    """Sampled fields need a random walk with a finite noise: ``illumination_prior`` > 0."""
    if illumination.fit == "sampled" and illumination.prior_weight <= 0:
        raise PfsegError(
            "energy.illumination_prior: must be above 0 with energy.illumination_fit: sampled (the random walk's "
            f"noise is the key residual over its square root), got {illumination.prior_weight}"
        )


def step_std(illumination, noise: float) -> float:
    """The random walk's std per coefficient: the key residual ``noise`` over the square root of the ridge weight."""
    return float(noise) / np.sqrt(illumination.prior_weight)  # > 0: check_sampled


def particle_work(illumination, state, parents, raw, seen, hold, window, rng):
    """(ParticleFields, predicted (N, 2K)) for a step, or (None, None) when the fields are the cloud's.

    ``raw`` is the whole presmoothed frame, ``seen`` and ``hold`` the
    window's cloud-normalised frame and held pixels; under ``sampled`` the
    random walk's noise is drawn here, in the calling thread, from ``rng``.
    """
    if state.cloud.particle_fields is None or raw is None:
        return None, None
    rows, cols = window.slices
    basis = np.ascontiguousarray(illumination.basis(raw.shape)[:, rows, cols])
    predicted = state.cloud.particle_fields[parents]
    fit = illumination.fit == "particle"
    if not fit:
        predicted = predicted + rng.normal(size=predicted.shape) * step_std(illumination, state.key.noise)
    work = ParticleFields(
        fit,
        np.ascontiguousarray(raw[rows, cols], dtype=np.float64),
        seen,
        hold,
        basis,
        illumination.prior_weight,
        illumination.band,
        state.key.contrast,
    )
    return work, predicted


def carried(tracked, W):
    """((N, 2K) the tracked particles' fields, their weighted mean (2K,)); (None, None) if they carry none."""
    if not tracked or tracked[0].fields is None:
        return None, None
    thetas = np.array([t.fields for t in tracked])
    return thetas, np.asarray(W) @ thetas
