"""Region fields fitted in closed form: a known field is recovered, and under it the true contour stays the minimum."""

import numpy as np
import pytest

from pfseg.levelset import Flow, energy, sdf_from_mask
from pfseg.levelset.illumination import Fields, fit_fields, legendre_basis, normalised_by, normalised_frame

from ..helpers import disk


def _scene(shape=(80, 96), seed=0, noise=0.02):
    basis = legendre_basis(shape, 2)
    # light from the right: the background there is brighter than the object's darkest side
    truth = Fields(np.array([0.8, 0.05, 0.25, 0.05, 0.04, -0.03]), np.array([0.3, 0.02, 0.35, 0.0, -0.02, 0.02]))
    a, b = truth.values(basis)
    mask = disk(shape, 40, 50, 18)
    image = np.where(mask, a, b) + np.random.default_rng(seed).normal(0, noise, shape)
    return image, mask, basis, truth


def test_legendre_basis_is_orthogonal_and_starts_with_one():
    basis = legendre_basis((201, 201), 2)
    assert basis.shape == (6, 201, 201) and np.all(basis[0] == 1)
    gram = np.einsum("kij,lij->kl", basis, basis) / basis[0].size
    assert np.allclose(gram - np.diag(np.diag(gram)), 0, atol=0.02)
    assert legendre_basis((5, 7), 0).shape == (1, 5, 7) and legendre_basis((5, 7), 1).shape == (3, 5, 7)
    with pytest.raises(ValueError, match="degree"):
        legendre_basis((5, 5), 3)


def test_fit_recovers_a_known_field_given_the_contour():
    image, mask, basis, truth = _scene()
    fitted = fit_fields(image, sdf_from_mask(mask), basis, band=1000.0)
    a, b = fitted.values(basis)
    a_true, b_true = truth.values(basis)
    # the fields where they are fitted (and the coefficients that matter there)
    assert np.abs(a - a_true)[mask].max() < 0.02 and np.abs(b - b_true)[~mask].max() < 0.02
    # a strong prior holds the fit at the prior; none leaves it free
    held = fit_fields(image, sdf_from_mask(mask), basis, 1000.0, prior=Fields.constant(0.5, 0.5, 6), prior_weight=1e9)
    assert np.allclose(held.inside, [0.5, 0, 0, 0, 0, 0], atol=1e-4)


def test_normalised_frame_puts_the_object_at_one_and_its_surroundings_at_zero():
    image, mask, basis, truth = _scene(noise=0.0)
    seen = normalised_frame(image, truth, basis, contrast=0.5)
    assert np.allclose(seen[mask], 1.0) and np.allclose(seen[~mask], 0.0)


def test_under_a_slowly_varying_field_the_true_contour_keeps_its_energy_minimum():
    image, mask, basis, truth = _scene()
    flow = Flow(stats="fixed", fixed_means=(1.0, 0.0), potential="truncated", mu=0.0)
    fitted = fit_fields(image, sdf_from_mask(mask), basis, band=1000.0)
    seen = normalised_frame(image, fitted, basis, contrast=0.5)
    whole = (0, mask.shape[0], 0, mask.shape[1])  # the region energy over the whole frame, as the tracker sums it
    cc = np.arange(mask.shape[1])[None, :] * np.ones((mask.shape[0], 1))
    leak = mask | (cc >= 88)  # the contour run out into the bright background at the right edge
    others = [np.roll(mask, d, axis=1) for d in (-4, -2, 2, 4)] + [disk(mask.shape, 40, 50, 18 + g) for g in (-3, 3)]
    best = energy(seen, sdf_from_mask(mask), flow, window=whole)["total"]
    for other in [*others, leak]:
        assert energy(seen, sdf_from_mask(other), flow, window=whole)["total"] > best
    # on the raw frame with one mean per region the bright background passes for the object
    raw = Flow(stats="fixed", fixed_means=(float(image[mask].mean()), float(image[~mask].mean())), mu=0.0)
    assert (
        energy(image, sdf_from_mask(leak), raw, window=whole)["total"]
        < energy(image, sdf_from_mask(mask), raw, window=whole)["total"]
    )


def test_a_frame_without_contrast_normalises_to_finite_values():
    """A constant key frame has no contrast: its fields are equal, and the frame seen through them stays finite."""
    flat = np.zeros((20, 30))
    out = normalised_by(flat, flat, flat, 0.0)
    assert np.isfinite(out).all() and np.all(out == 0)
