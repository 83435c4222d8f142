"""Each particle's own fields: the closed-form refit given its contour, and the random walk's cost."""

import numpy as np

from pfseg.levelset import sdf_from_mask
from pfseg.levelset.illumination import Fields, legendre_basis
from pfseg.tracking.particle_fields import ParticleFields

from ..helpers import disk


def scene(shape=(48, 64)):
    basis = legendre_basis(shape, 2)
    truth = Fields(np.array([1.0, 0.2, -0.1, 0.05, 0.0, 0.03]), np.array([0.3, 0.1, 0.05, 0.0, -0.02, 0.0]))
    mask = disk(shape, 24, 30, 10)
    a, b = truth.values(basis)
    return np.where(mask, a, b), mask, basis, truth


def work(raw, basis, fit, prior_weight=0.0, hold=None, seen=None):
    seen = np.full(raw.shape, 0.5) if seen is None else seen
    return ParticleFields(fit, raw, seen, hold, basis, prior_weight, 6.0, 0.7)


def test_pf_mt_refits_a_particles_fields_given_its_contour():
    raw, mask, basis, truth = scene()
    predicted = Fields.constant(0.9, 0.4, 6).as_vector()
    theta, frame = work(raw, basis, True).seen_through(sdf_from_mask(mask), predicted)
    assert np.allclose(theta, truth.as_vector(), atol=1e-6)
    # seen through its fields, the object is at 1 and its surroundings at 0
    assert np.allclose(frame[mask], 1.0, atol=1e-6) and np.allclose(frame[~mask], 0.0, atol=1e-6)


def test_sampled_fields_are_used_as_drawn_and_cost_nothing_more():
    raw, mask, basis, truth = scene()
    drawn = Fields.constant(1.0, 0.3, 6).as_vector()
    w = work(raw, basis, False)
    theta, frame = w.seen_through(sdf_from_mask(mask), drawn)
    assert np.array_equal(theta, drawn)
    a, b = Fields.constant(1.0, 0.3, 6).values(basis)
    assert np.allclose(frame, (raw - b) / (a - b))
    assert w.change_cost(truth.as_vector(), drawn) == 0.0


def test_the_random_walks_cost_is_the_ridge_in_region_energy_pixels():
    raw, _, basis, _ = scene()
    w = work(raw, basis, True, prior_weight=200.0)
    theta, predicted = np.zeros(12), np.zeros(12)
    theta[0] = 0.07
    # lambda |d theta|^2 / c^2 with c = 0.7
    assert np.isclose(w.change_cost(theta, predicted), 200.0 * 0.07**2 / 0.49)
    assert w.change_cost(predicted, predicted) == 0.0


def test_held_pixels_show_what_the_clouds_frame_shows():
    raw, mask, basis, _ = scene()
    hold = np.zeros(raw.shape, np.uint8)
    hold[:5] = 1
    seen = np.full(raw.shape, 0.5)
    _, frame = work(raw, basis, True, hold=hold, seen=seen).seen_through(sdf_from_mask(mask), np.zeros(12))
    assert np.all(frame[:5] == 0.5)
