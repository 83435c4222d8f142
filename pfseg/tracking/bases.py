"""Effective bases of the deformation: what the particle filter samples.

``DeformBasis``: translation (2) plus the normal displacement at K basis
points spaced by arclength on the contour, interpolated periodically
(cubic spline or band-limited Fourier) to every contour point.
``AffineBasis``: the 6 affine parameters about the region's centroid.

Each basis moves a level set by a state vector ``v`` (the per-frame change,
the velocity of the Gauss-Markov dynamics) and returns a signed distance.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

from ..levelset import kernels

INTERPOLATIONS = ("spline", "fourier")
# how pfseg.smoothing.kernels.predicted_residuals moves a contour point by a state
MOVE_SPLINE, MOVE_FOURIER, MOVE_AFFINE = 0, 1, 2


@dataclass(frozen=True)
class ContourMoves:
    """Many states as the arrays a compiled contour move reads (N states; unused parts are placeholders).

    ``kind`` one of ``MOVE_SPLINE``, ``MOVE_FOURIER``, ``MOVE_AFFINE``;
    ``translations`` (N, 2); for the deformation bases the interpolants'
    ``y``, ``second`` (N, K), ``freq`` (F,), ``a``, ``b`` (N, F); for the
    affine basis ``linear`` (N, 2, 2), the map ``I + [[a, b], [c, d]]``.
    """

    kind: int
    translations: np.ndarray
    y: np.ndarray
    second: np.ndarray
    freq: np.ndarray
    a: np.ndarray
    b: np.ndarray
    linear: np.ndarray


def periodic_basis_matrix(s, K, kind="spline"):
    """(P, K) matrix taking values at the knots k / K (k = 0..K-1) to values at ``s`` in [0, 1).

    The interpolant is periodic with period 1: a periodic cubic spline or
    the band-limited trigonometric interpolant (Dirichlet kernel).
    """
    s = np.asarray(s, dtype=float) % 1.0
    if K < 3:
        raise ValueError(f"K must be >= 3, got {K}")
    if kind == "spline":
        return _spline_matrix(K)(s)
    if kind == "fourier":
        x = s[:, None] - np.arange(K)[None, :] / K
        m = np.arange(-(K // 2), K // 2 + 1)
        weights = np.ones(len(m))
        if K % 2 == 0:
            weights[[0, -1]] = 0.5  # split the Nyquist term so the interpolant is real
        return (weights * np.cos(2 * np.pi * x[..., None] * m)).sum(-1) / K
    raise ValueError(f"kind must be one of {INTERPOLATIONS}, got {kind!r}")


@lru_cache(maxsize=32)
def _spline_matrix(K):
    knots = np.arange(K + 1) / K
    eye = np.vstack([np.eye(K), np.eye(K)[:1]])
    return CubicSpline(knots, eye, bc_type="periodic")


def contour_parametrisation(phi, reach):
    """Zero-level segments of ``phi`` and the arclength parameter of their ends.

    Components are closed (``phi`` is padded), ordered longest first, each
    starting at its top-most point; the parameter runs over their
    concatenated length, normalised to [0, 1).

    Returns
    -------
    segments : (S, 4) ndarray of (r0, c0, r1, c1)
    s : (S, 2) ndarray, parameter of each segment's two ends
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if phi.ndim != 2:
        raise ValueError(f"phi must be 2-D, got shape {phi.shape}")
    return kernels.arclength_segments(phi, float(reach))


@lru_cache(maxsize=32)
def _periodic_second_derivatives(K):
    """(K, K) matrix taking knot values to the second derivatives of their periodic cubic spline (scipy's)."""
    return np.ascontiguousarray(_spline_matrix(K).derivative(2)(np.arange(K) / K))


def interpolant(knots, kind="spline"):
    """The coefficients :func:`kernels.interpolant_values` needs for the periodic interpolant of ``knots``.

    Returns ``(spline, y, second, freq, a, b)``: the knot values and their
    periodic-spline second derivatives, or the frequencies and cosine/sine
    amplitudes of the band-limited trigonometric interpolant.
    """
    y = np.ascontiguousarray(knots, dtype=np.float64)
    K = len(y)
    if K < 3:
        raise ValueError(f"K must be >= 3, got {K}")
    if kind == "spline":
        none = np.zeros(0)
        return True, y, _periodic_second_derivatives(K) @ y, none, none, none
    if kind == "fourier":
        m = np.arange(-(K // 2), K // 2 + 1, dtype=np.float64)
        weights = np.ones(len(m))
        if K % 2 == 0:
            weights[[0, -1]] = 0.5  # split the Nyquist term so the interpolant is real
        angle = 2 * np.pi * np.outer(m, np.arange(K)) / K
        return False, y, y, m, weights * (np.cos(angle) @ y) / K, weights * (np.sin(angle) @ y) / K
    raise ValueError(f"kind must be one of {INTERPOLATIONS}, got {kind!r}")


def periodic_values(s, knots, kind="spline"):
    """The periodic interpolant of ``knots`` (K,) at k / K, at the parameters ``s`` (P,).

    Equal to ``periodic_basis_matrix(s, K, kind) @ knots``, without forming the matrix.
    """
    return kernels.interpolant_values(np.ascontiguousarray(s, dtype=np.float64), *interpolant(knots, kind))


class DeformBasis:
    """Translation (rows, columns) and K normal displacements at arclength-spaced basis points."""

    name = "deform"
    translation = slice(0, 2)

    def __init__(self, K=8, interpolation="spline"):
        if K < 3:
            raise ValueError(f"K must be >= 3, got {K}")
        self.K = K
        self.interpolation = interpolation
        self.dim = 2 + K

    def noise_std(self, translation_px, deform_px, affine_frac):
        return np.r_[translation_px, translation_px, np.full(self.K, deform_px)]

    def max_displacement(self, v, extent):
        """A bound on how far the states ``v`` (N, dim) move any contour point, in pixels.

        The interpolants overshoot their knot values a little (a periodic
        cubic spline by well under 2x, the Dirichlet kernel by about log K).
        """
        v = np.atleast_2d(v)
        overshoot = 2.0 if self.interpolation == "spline" else 1.0 + np.log(self.K)
        return float(np.max(np.hypot(v[:, 0], v[:, 1]) + overshoot * np.abs(v[:, 2:]).max(axis=1)))

    def apply(self, phi, v, reach):
        """Move the zero level of ``phi`` by the state ``v``; returns a signed distance out to ``reach``.

        One compiled call (:func:`kernels.deform_move`), free of the GIL, so
        particles moved in threads run side by side.
        """
        v = np.asarray(v, dtype=float)
        phi = np.ascontiguousarray(phi, dtype=np.float64)
        return kernels.deform_move(
            phi, float(reach), float(v[0]), float(v[1]), bool(np.any(v[2:])), *interpolant(v[2:], self.interpolation)
        )

    def contour_moves(self, states) -> ContourMoves:
        """The states ``(N, dim)`` as :class:`ContourMoves` (translation and each one's interpolant)."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        n = len(states)
        coefficients = [interpolant(v[2:], self.interpolation) for v in states]
        spline = self.interpolation == "spline"
        y = np.array([c[1] for c in coefficients]).reshape(n, -1)
        second = np.array([c[2] for c in coefficients]).reshape(n, -1)
        if spline:
            freq, a, b = np.zeros(1), np.zeros((n, 1)), np.zeros((n, 1))
        else:
            freq = coefficients[0][3] if n else np.zeros(1)
            a = np.array([c[4] for c in coefficients]).reshape(n, -1)
            b = np.array([c[5] for c in coefficients]).reshape(n, -1)
        return ContourMoves(
            MOVE_SPLINE if spline else MOVE_FOURIER,
            np.ascontiguousarray(states[:, self.translation]),
            np.ascontiguousarray(y),
            np.ascontiguousarray(second),
            np.ascontiguousarray(freq, dtype=float),
            np.ascontiguousarray(a),
            np.ascontiguousarray(b),
            np.zeros((n, 2, 2)),
        )


class AffineBasis:
    """x' = c + (I + [[a, b], [c, d]]) (x - c) + t about the region's centroid c; state (a, b, c, d, t_r, t_c)."""

    name = "affine"
    dim = 6
    translation = slice(4, 6)

    def noise_std(self, translation_px, deform_px, affine_frac):
        return np.r_[np.full(4, affine_frac), translation_px, translation_px]

    def max_displacement(self, v, extent):
        """A bound on how far the states ``v`` (N, 6) move a contour point within ``extent`` pixels of the centre."""
        v = np.atleast_2d(v)
        linear = np.linalg.norm(v[:, :4].reshape(-1, 2, 2), ord=2, axis=(1, 2))
        return float(np.max(np.hypot(v[:, 4], v[:, 5]) + linear * extent))

    def apply(self, phi, v, reach):
        """Map the region of ``phi`` by the state ``v`` about its centroid; returns a signed distance out to ``reach``."""
        v = np.asarray(v, dtype=float)
        Minv = np.linalg.inv(np.eye(2) + v[:4].reshape(2, 2))
        return kernels.affine_move(
            np.ascontiguousarray(phi, dtype=np.float64),
            Minv[0, 0],
            Minv[0, 1],
            Minv[1, 0],
            Minv[1, 1],
            float(v[4]),
            float(v[5]),
            float(reach),
        )

    def contour_moves(self, states) -> ContourMoves:
        """The states ``(N, 6)`` as :class:`ContourMoves` (translation and linear map)."""
        states = np.atleast_2d(np.asarray(states, dtype=float))
        n = len(states)
        none = np.zeros((n, 1))
        linear = np.eye(2)[None] + states[:, :4].reshape(-1, 2, 2)
        return ContourMoves(
            MOVE_AFFINE,
            np.ascontiguousarray(states[:, self.translation]),
            none,
            none,
            np.zeros(1),
            none,
            none,
            np.ascontiguousarray(linear),
        )
