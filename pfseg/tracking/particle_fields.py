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
from .illumination import UNCERTAIN_PX, Illumination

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


@dataclass(frozen=True)
class PerParticle(Illumination):
    """``illumination_fit: particle`` (PF-MT over the fields) or ``sampled`` (drawn): each particle's own fields.

    The cloud's fit (:class:`~pfseg.tracking.illumination.Illumination`) still runs beside it.
    """

    def __post_init__(self):
        if self.fit not in PER_PARTICLE:
            raise ValueError(f"fit must be one of {PER_PARTICLE}, got {self.fit!r}")
        if self.fit == "sampled" and self.prior_weight <= 0:  # the random walk needs a finite noise
            raise PfsegError(
                "energy.illumination_prior: must be above 0 with energy.illumination_fit: sampled (the random walk's "
                f"noise is the key residual over its square root), got {self.prior_weight}"
            )

    def key_fields(self, lit, n: int):
        """(n, 2K) every particle's fields at a key frame: the key fit."""
        return None if lit is None else np.tile(lit.fields.as_vector(), (n, 1))

    def step_std(self, noise: float) -> float:
        """The random walk's std per coefficient: the key residual ``noise`` over the square root of the ridge weight."""
        return float(noise) / np.sqrt(self.prior_weight)  # > 0: checked when made

    def work(self, state, parents, raw, seen, hold, window, rng):
        """(ParticleFields, predicted (N, 2K)) for a step.

        ``raw`` is the whole presmoothed frame, ``seen`` and ``hold`` the
        window's cloud-normalised frame and held pixels; under ``sampled`` the
        random walk's noise is drawn here, in the calling thread, from ``rng``.
        """
        if state.cloud.particle_fields is None or raw is None:
            return None, None
        rows, cols = window.slices
        basis = np.ascontiguousarray(self.basis(raw.shape)[:, rows, cols])
        predicted = state.cloud.particle_fields[parents]
        fit = self.fit == "particle"
        if not fit:
            predicted = predicted + rng.normal(size=predicted.shape) * self.step_std(state.key.noise)
        raw_window = np.ascontiguousarray(raw[rows, cols], dtype=np.float64)
        work = ParticleFields(fit, raw_window, seen, hold, basis, self.prior_weight, self.band, state.key.contrast)
        return work, predicted

    def carried(self, tracked, W):
        """((N, 2K) the tracked particles' fields, their weighted mean (2K,)); (None, None) if they carry none."""
        if not tracked or tracked[0].fields is None:
            return None, None
        thetas = np.array([t.fields for t in tracked])
        return thetas, np.asarray(W) @ thetas


def illumination_of(ec) -> Illumination | None:
    """How the tracker follows the illumination under the ``energy`` config section ``ec``; None when it does not."""
    if ec.illumination != "field":
        return None
    cls = PerParticle if ec.illumination_fit in PER_PARTICLE else Illumination
    return cls(ec.illumination_degree, ec.illumination_prior, ec.stats_band, ec.illumination_fit)
