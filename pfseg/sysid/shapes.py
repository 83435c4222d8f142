"""Landmark shape models: the Active Shape Model (ASM) and the nonstationary shape activity (NSSA).

A shape is M landmarks as a complex vector ``z`` (x + iy), centred and of
unit norm (a preshape); rotation is removed by aligning.  Both models use
a ``PCA_DIM``-dimensional PCA and an AR(1) per PCA coefficient:

- **ASM** models the shapes around one mean: the full Procrustes mean
  ``mu`` (the leading eigenvector of ``sum z z^H``), every shape aligned to
  it, its tangent coordinates ``(I - mu mu^H) z`` on a PCA basis.
- **NSSA** models the shape *velocity*: ``z_t`` aligned to ``z_{t-1}``, its
  tangent coordinates at the previous shape ``v_t = (I - z_{t-1} z_{t-1}^H) z_t``
  on a PCA basis of the velocities; the shape follows as
  ``z_t = sqrt(1 - |v_t|^2) z_{t-1} + v_t``.  The mean shape may drift.

The one-step modelling error of a model is the squared full Procrustes
distance between ``z_t`` and the shape the model predicts from
``z_{t-1}`` (for ASM its coefficients, for NSSA its velocity), averaged
over frames 2..T-1 (frame 1 has no velocity before it for NSSA to
continue; both models are measured on the same frames), in sample:
fitted and measured on the same sequence.  A change in how the shape moves shows as a jump of NSSA's
per-frame error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .dynamics import fit_ar

MODELS = ("nssa", "asm", "both")
PCA_DIM = 10
# a frame's NSSA error is a jump when above the median by this many robust spreads (1.4826 MAD)
JUMP_SPREADS = 6.0
MIN_FRAMES = 4


def preshapes(points) -> np.ndarray:
    """(T, M) complex preshapes (centred, unit norm) of landmark sequences ``points`` (T, M, 2) in (row, column)."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 3 or p.shape[2] != 2:
        raise ValueError(f"points must be (T, M, 2), got shape {p.shape}")
    z = p[..., 1] + 1j * p[..., 0]
    z = z - z.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(z, axis=1, keepdims=True)
    if np.any(norm <= 0):
        raise ValueError("a frame's landmarks all coincide: no shape")
    return z / norm


def aligned(z, reference):
    """``z`` (..., M) rotated to best match ``reference`` (M,) (both preshapes, so the scale is fixed)."""
    inner = z @ np.conj(reference)
    return z * (np.conj(inner) / np.maximum(np.abs(inner), 1e-300))[..., None]


def procrustes_sq(a, b):
    """Squared full Procrustes distance ``1 - |<a, b>|^2 / (|a|^2 |b|^2)`` per row of (..., M) arrays."""
    num = np.abs(np.sum(a * np.conj(b), axis=-1)) ** 2
    return 1.0 - num / np.maximum(np.sum(np.abs(a) ** 2, -1) * np.sum(np.abs(b) ** 2, -1), 1e-300)


def _real(c):
    return np.concatenate([c.real, c.imag], axis=-1)


def _complex(r):
    m = r.shape[-1] // 2
    return r[..., :m] + 1j * r[..., m:]


@dataclass(frozen=True)
class CoefficientAR:
    """An AR(p) per PCA coefficient around its mean, fitted as sysid fits each harmonic (:func:`.dynamics.fit_ar`).

    ``mean`` (D,); ``coefficients`` per PCA coefficient its ``phi_1..phi_p``
    (least squares, p by AIC up to ``max_order``; none when the series is
    too short for an AR(1)).
    """

    mean: np.ndarray
    coefficients: tuple

    @classmethod
    def fit(cls, c, max_order=1) -> CoefficientAR:
        """Fit each column of a (T, D) series apart."""
        fits = [fit_ar(c[:, j], max_order) for j in range(c.shape[1])]
        return cls(c.mean(axis=0), tuple(np.array(f["coefficients"] if f else []) for f in fits))

    @property
    def phi(self) -> np.ndarray:
        """(D,) the first AR coefficient of each PCA coefficient (0 where none was fitted)."""
        return np.array([p[0] if len(p) else 0.0 for p in self.coefficients])

    @property
    def orders(self) -> list:
        return [len(p) for p in self.coefficients]

    def predicted(self, c) -> np.ndarray:
        """(T, D) one-step predictions of every row of ``c`` (T, D) from the rows before (lags before 0: the mean)."""
        x = c - self.mean
        out = np.zeros_like(x)
        for j, phi in enumerate(self.coefficients):
            for k, a in enumerate(phi, start=1):
                out[k:, j] += a * x[:-k, j]
        return self.mean + out


@dataclass(frozen=True)
class ShapeModelFit:
    """A fitted model: its PCA basis (2M, D), the AR of the coefficients, the coefficients (T', D), per-frame errors."""

    name: str
    basis: np.ndarray
    ar: CoefficientAR
    coefficients: np.ndarray
    errors: np.ndarray  # (T - 1,) one-step modelling error of frames 1..T-1
    captured: float  # share of the tangent vectors' power the PCA keeps

    @property
    def error(self) -> float:
        """Mean one-step error over frames 2..T-1, where both models have their inputs (NSSA a velocity)."""
        return float(self.errors[1:].mean())


def _pca(vectors, dim):
    """(basis (2M, D), coefficients (T, D), captured share) of real (T, 2M) vectors, without centring."""
    u, s, vt = np.linalg.svd(vectors, full_matrices=False)
    d = min(dim, len(s))
    total = float((s**2).sum())
    return vt[:d].T, vectors @ vt[:d].T, float((s[:d] ** 2).sum() / total) if total > 0 else 1.0


def _procrustes_mean(z):
    """The full Procrustes mean of preshapes (T, M): the leading eigenvector of ``sum z z^H``."""
    # sum z z^H = conj(Z^H Z) for the (T, M) stack Z = U S V^H: its leading eigenvector is conj(V[:, 0]),
    # the first row of V^H, found without forming the M x M matrix
    _, _, vh = np.linalg.svd(z, full_matrices=False)
    return vh[0]


def fit_asm(z, dim=PCA_DIM, max_order=1) -> ShapeModelFit:
    """ASM: tangent coordinates at the Procrustes mean, PCA, AR(p) per coefficient; errors of frames 1..T-1."""
    mu = _procrustes_mean(z)
    za = aligned(z, mu)
    tangent = za - np.outer(za @ np.conj(mu), mu)
    basis, c, captured = _pca(_real(tangent), dim)
    ar = CoefficientAR.fit(c, max_order)
    t_hat = _complex(ar.predicted(c)[1:] @ basis.T)
    norm2 = np.clip(np.sum(np.abs(t_hat) ** 2, axis=1, keepdims=True), 0, 1)
    z_hat = np.sqrt(1 - norm2) * mu + t_hat  # the tangent point back on the preshape sphere
    return ShapeModelFit("asm", basis, ar, c, procrustes_sq(z_hat, za[1:]), captured)


def shape_velocities(z):
    """(aligned (T, M), velocities (T - 1, M)): every shape aligned to the one before, its tangent vector there."""
    seq = [z[0]]
    for t in range(1, len(z)):
        seq.append(aligned(z[t], seq[-1]))
    seq = np.array(seq)
    prev = seq[:-1]
    inner = np.sum(seq[1:] * np.conj(prev), axis=1)
    return seq, seq[1:] - inner[:, None] * prev


def fit_nssa(z, dim=PCA_DIM, max_order=1) -> ShapeModelFit:
    """NSSA: shape velocities in the previous shape's tangent space, PCA, AR(p) per coefficient."""
    seq, v = shape_velocities(z)
    basis, c, captured = _pca(_real(v), dim)
    ar = CoefficientAR.fit(c, max_order)
    # the velocity of frame 1 has no predecessor: predicted by the AR's mean, as the model would start
    c_hat = ar.predicted(c)
    v_hat = _complex(c_hat @ basis.T)
    prev = seq[:-1]
    v_hat = v_hat - np.sum(v_hat * np.conj(prev), axis=1)[:, None] * prev  # into the tangent space at z_{t-1}
    norm2 = np.clip(np.sum(np.abs(v_hat) ** 2, axis=1, keepdims=True), 0, 1)
    z_hat = np.sqrt(1 - norm2) * prev + v_hat
    return ShapeModelFit("nssa", basis, ar, c, procrustes_sq(z_hat, seq[1:]), captured)


def jumps(errors, spreads=JUMP_SPREADS) -> list:
    """Frames (1-based in the sequence) whose error is above the median by ``spreads`` robust spreads."""
    e = np.asarray(errors, dtype=float)
    med = np.median(e)
    spread = 1.4826 * np.median(np.abs(e - med))
    if spread <= 0:
        return []
    return [int(t) + 1 for t in np.flatnonzero(e > med + spreads * spread)]


def shape_models(points, model="both", dim=PCA_DIM, max_order=1) -> dict:
    """ASM and/or NSSA fitted to landmarks ``points`` (T, M, 2); the ``shape_models`` part of sysid.json.

    Parameters
    ----------
    points : (T, M, 2) ndarray
        Landmarks per frame in corresponding order (rows, columns).
    model : {'nssa', 'asm', 'both'}
    dim : int
        PCA dimension of either model.
    max_order : int
        Largest AR order per PCA coefficient, chosen by AIC (1: AR(1), as
        the NSSA and ASM comparisons of Vaswani et al. define them).

    Returns
    -------
    dict: per model its mean one-step modelling error (squared full
    Procrustes distance), per-frame errors, the PCA's captured power and
    the AR coefficients; for NSSA the frames where its error jumps; with
    both, the ratio ASM / NSSA.
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    z = preshapes(points)
    if len(z) < MIN_FRAMES:
        raise ValueError(f"shape models need at least {MIN_FRAMES} frames, got {len(z)}")
    fits = {}
    if model in ("asm", "both"):
        fits["asm"] = fit_asm(z, dim, max_order)
    if model in ("nssa", "both"):
        fits["nssa"] = fit_nssa(z, dim, max_order)
    out: dict[str, Any] = {
        name: {
            "error": f.error,
            "per_frame": [float(e) for e in f.errors],
            "pca_dim": int(f.basis.shape[1]),
            "pca_captured": round(f.captured, 6),
            "ar_orders": f.ar.orders,
            "ar_coefficients": [[round(float(a), 6) for a in p] for p in f.ar.coefficients],
        }
        for name, f in fits.items()
    }
    if "nssa" in fits:  # frame 1 left out: its velocity has no predecessor to be predicted from
        out["nssa"]["jumps"] = [j + 1 for j in jumps(fits["nssa"].errors[1:])]
    if len(fits) == 2:
        out["asm_over_nssa"] = float(fits["asm"].error / max(fits["nssa"].error, 1e-300))
    out["landmarks"] = int(z.shape[1])
    out["error_definition"] = (
        "mean over frames 2..T-1 of the squared full Procrustes distance between the shape and the model's "
        "one-step prediction from the previous frame(s); per_frame lists frames 1..T-1"
    )
    return out
