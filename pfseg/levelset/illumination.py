"""Intensity fields that vary in space: one smooth field per region, fitted in closed form given a contour.

A frame under changing illumination, a bias field or a gain change is
modelled as

    Y(x) = a(x) inside the contour,  b(x) outside,  plus noise,

with ``a`` and ``b`` low-order 2-D Legendre polynomials on the window
(degree 2: six coefficients each; degree 0: the two region means).  A
multiplicative field ``L(x)`` on fixed means is the special case
``a = c_in L``, ``b = c_out L``; separate fields also follow a contrast
that changes sign along the path.  Given a contour the fields are the
(ridge-regularised) least-squares fit of the pixels of each region
(:func:`fit_fields`); the frame seen through them,
``(Y - b) / (a - b)``, has the object at 1 and its surroundings at 0
everywhere (:func:`normalised_frame`), so the region energies with fixed
means (1, 0) apply unchanged.

Knows nothing of configs, files or random generators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the fields' contrast |a - b| never falls below this share of the mean contrast where the frame is
# normalised: where the object and its surroundings look alike there is no evidence, not an infinite one
MIN_CONTRAST_SHARE = 0.1
# and never below this (intensity units): a key frame whose region looks like its surroundings (a constant
# frame) has no contrast to share, and its frames divided by zero would be NaN
MIN_FIELD_CONTRAST = 1e-6
# each region's fit uses at most this many pixels (a regular subsample): the fields are smooth
MAX_FIT_PIXELS = 4096


def legendre_basis(shape, degree: int) -> np.ndarray:
    """(K, M, N) 2-D Legendre polynomials of total degree <= ``degree`` on ``shape``, coordinates in [-1, 1].

    K = (degree + 1)(degree + 2) / 2: 1 for degree 0, 3 for 1, 6 for 2.  The
    first is the constant 1.
    """
    if degree not in (0, 1, 2):
        raise ValueError(f"degree must be 0, 1 or 2, got {degree}")
    m, n = int(shape[0]), int(shape[1])
    r = np.linspace(-1.0, 1.0, m)[:, None] * np.ones((1, n))
    c = np.ones((m, 1)) * np.linspace(-1.0, 1.0, n)[None, :]
    terms = [np.ones((m, n))]
    if degree >= 1:
        terms += [r, c]
    if degree >= 2:
        terms += [0.5 * (3 * r * r - 1), r * c, 0.5 * (3 * c * c - 1)]
    return np.stack(terms)


@dataclass(frozen=True)
class Fields:
    """The coefficients (K,) of the inside field ``a`` and the outside field ``b`` on a window's Legendre basis."""

    inside: np.ndarray
    outside: np.ndarray

    @classmethod
    def constant(cls, c_in: float, c_out: float, K: int) -> Fields:
        """Fields equal to the region means everywhere."""
        a, b = np.zeros(K), np.zeros(K)
        a[0], b[0] = c_in, c_out
        return cls(a, b)

    def values(self, basis: np.ndarray):
        """(a, b): the two fields on the basis's grid, each (M, N)."""
        return np.tensordot(self.inside, basis, axes=1), np.tensordot(self.outside, basis, axes=1)

    def as_vector(self) -> np.ndarray:
        return np.concatenate([self.inside, self.outside])


def fit_fields(
    image, phi, basis, band: float, prior: Fields | None = None, prior_weight: float = 0.0, margin: float = 0.0
) -> Fields:
    """The fields that best explain ``image`` given the contour ``phi`` (least squares, closed form).

    Parameters
    ----------
    image, phi : (M, N) ndarray
        The frame (on the window) and a level set, negative inside.
    basis : (K, M, N) ndarray
        :func:`legendre_basis` of the window.
    band : float
        The outside field is fitted on pixels within ``band`` of the contour
        (the surroundings the region energy compares the object with).
    margin : float
        Pixels within ``margin`` of the contour are left out of both fits:
        where the contour is only a prediction (the last estimate, before
        the object moved) their region is uncertain.
    prior, prior_weight : Fields, float
        Ridge pull towards ``prior`` (the fields the dynamics predict):
        ``prior_weight`` pixels' worth per coefficient.  With weight 0 the
        fit is plain least squares; a region with no pixels (or fewer than
        coefficients, without a prior) keeps the prior (or 0).

    Returns
    -------
    Fields
    """
    image = np.asarray(image, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    if image.shape != phi.shape or basis.shape[1:] != image.shape:
        raise ValueError(f"image {image.shape}, phi {phi.shape} and basis {basis.shape} must share the grid")
    K = basis.shape[0]
    prior = prior if prior is not None else Fields(np.zeros(K), np.zeros(K))
    inside = phi < -margin
    outside = (phi >= margin) & (phi < margin + band)
    return Fields(
        _region_fit(image, basis, inside, prior.inside, prior_weight),
        _region_fit(image, basis, outside, prior.outside, prior_weight),
    )


def _region_fit(image, basis, region, prior, prior_weight):
    """Ridge least squares of ``image`` on ``basis`` over the pixels of ``region`` (a regular subsample)."""
    idx = np.flatnonzero(region.ravel())
    if len(idx) == 0:
        return np.array(prior, dtype=float)
    if len(idx) > MAX_FIT_PIXELS:
        idx = idx[:: int(np.ceil(len(idx) / MAX_FIT_PIXELS))]
    A = basis.reshape(basis.shape[0], -1)[:, idx].T  # (P, K)
    y = image.ravel()[idx]
    K = A.shape[1]
    if prior_weight <= 0 and len(idx) < K:
        return np.array(prior, dtype=float)
    # each sampled pixel stands for ``w`` of the region's; the prior counts as prior_weight pixels per coefficient
    w = np.count_nonzero(region) / len(idx)
    lhs = w * (A.T @ A) + prior_weight * np.eye(K)
    rhs = w * (A.T @ y) + prior_weight * np.asarray(prior, dtype=float)
    return np.linalg.lstsq(lhs, rhs, rcond=None)[0]


def normalised_frame(image, fields: Fields, basis, contrast: float) -> np.ndarray:
    """``(Y - b) / (a - b)``: the object at 1 and its surroundings at 0, whatever the illumination.

    ``contrast`` is the typical |a - b| (the key frame's); where the fields
    come closer than ``MIN_CONTRAST_SHARE`` of it, their difference is held
    at that, with its sign.
    """
    a, b = fields.values(basis)
    return normalised_by(image, a, b, contrast)


def normalised_by(image, a, b, contrast: float) -> np.ndarray:
    """:func:`normalised_frame` from the fields' values ``a``, ``b`` (M, N) already computed."""
    diff = a - b
    floor = max(MIN_CONTRAST_SHARE * abs(float(contrast)), MIN_FIELD_CONTRAST)
    diff = np.where(np.abs(diff) < floor, np.where(diff < 0, -floor, floor), diff)
    return (np.asarray(image, dtype=np.float64) - b) / diff
