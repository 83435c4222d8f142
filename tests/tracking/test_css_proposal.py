"""Covariance scaled sampling in the tracker: samples optimised to minima, minima merged and weighed by mass."""

from dataclasses import replace

import numpy as np

from pfseg.config import load_config
from pfseg.levelset import Flow, energy, reinitialise, sdf_from_mask
from pfseg.smc.css import hessian
from pfseg.tracking.bases import DeformBasis
from pfseg.tracking.css_proposal import CssModes, CssSettings, _hessian_box, found_modes
from pfseg.tracking.particle_work import converged_evolution, mode_tracking_settings

from ..helpers import dice, disk

REACH = 5.0
SETTINGS = CssSettings(scale=8.0, max_spread=5.0, max_modes=4, ar_coef=0.9)


def serial(fn, items):
    return [fn(x) for x in items]


def two_disks(shape=(60, 90)):
    """A frame with two bright disks: two minima of the region energy."""
    frame = np.zeros(shape)
    frame[disk(shape, 30, 25, 9)] = 1.0
    frame[disk(shape, 30, 65, 9)] = 1.0
    return frame


def flow():
    return Flow(mu=0.2, stats="fixed", fixed_means=(1.0, 0.0))


def sdf(mask):
    return reinitialise(sdf_from_mask(mask), REACH)


def optimiser(iterations=200):
    mt = mode_tracking_settings(load_config(), True)
    return replace(mt, iterations=iterations, to_convergence=True, shape_weight=0.0)


def test_optimisation_runs_to_convergence_and_stops_there():
    """A sample displaced from a disk settles on it, and a settled contour stops after one chunk."""
    frame = two_disks()
    start = sdf(disk(frame.shape, 33, 28, 7))
    phi, steps = converged_evolution(optimiser(), start, start, frame, flow(), None, None, 0.0)
    assert dice(phi < 0, disk(frame.shape, 30, 25, 9)) > 0.95
    assert steps < 200
    _, again = converged_evolution(optimiser(), phi, phi, frame, flow(), None, None, 0.0)
    assert again <= 10


def test_hessian_on_the_crop_equals_the_whole_frame():
    """Outside the crop no difference step changes the energy: the cropped Hessian is the whole frame's."""
    frame = two_disks((80, 120))
    frame += np.random.default_rng(0).normal(scale=0.1, size=frame.shape)
    phi = sdf(disk(frame.shape, 30, 25, 9))
    basis = DeformBasis(6, "spline")
    std = np.r_[1.0, 1.0, np.full(6, 0.8)]
    fl = flow()

    def cost_on(f, p):
        w = (0, f.shape[0], 0, f.shape[1])
        return lambda X: np.array([energy(f, basis.apply(p, x, REACH), fl, window=w)["total"] for x in X])

    whole = hessian(cost_on(frame, phi), np.zeros(basis.dim), std, "forward")
    r0, r1, c0, c1 = _hessian_box(phi, basis, std, REACH)
    assert (r1 - r0) * (c1 - c0) < 0.5 * frame.size
    crop = (slice(r0, r1), slice(c0, c1))
    cropped = hessian(cost_on(frame[crop], np.ascontiguousarray(phi[crop])), np.zeros(basis.dim), std, "forward")
    np.testing.assert_allclose(cropped, whole, rtol=1e-9, atol=1e-6)


def test_found_modes_merges_a_basin_and_weighs_by_height_volume_and_prior():
    frame = two_disks()
    left, right = sdf(disk(frame.shape, 30, 25, 9)), sdf(disk(frame.shape, 30, 65, 9))
    phis = np.stack([left, left, left, right])
    basis = DeformBasis(4, "spline")
    std = np.r_[1.0, 1.0, np.full(4, 0.5)]
    args = (frame, flow(), None, None, phis)
    # equal costs and priors: three particles in one minimum, one in the other
    modes = found_modes(*args, np.zeros(4), np.zeros(4), std, 10.0, basis, REACH, SETTINGS, serial)
    assert sorted(len(m) for m in modes.members) == [1, 3]
    W = np.exp(modes.particle_log_weights(4))
    np.testing.assert_allclose(W.sum(), 1.0)
    # the two minima are mirror images: equal Hessian volumes, so equal masses, shared among members
    np.testing.assert_allclose(W[:3].sum(), W[3], rtol=1e-6)
    np.testing.assert_allclose(W[0], W[1])
    # height: a cost lower by 10 sigma_obs^2 nats (times the scale) weighs e^10 more
    lower = found_modes(*args, np.array([0.0, 0, 0, -100.0]), np.zeros(4), std, 10.0, basis, REACH, SETTINGS, serial)
    w = np.exp(lower.particle_log_weights(4))
    np.testing.assert_allclose(w[3] / w[:3].sum(), np.exp(10.0), rtol=1e-6)
    # the temporal prior: the mode drawn from a prior component ten times heavier weighs ten times more
    prior = found_modes(*args, np.zeros(4), np.log([1, 1, 1, 10.0]), std, 10.0, basis, REACH, SETTINGS, serial)
    w = np.exp(prior.particle_log_weights(4))
    np.testing.assert_allclose(w[3] / w[:3].sum(), 10.0, rtol=1e-6)
    # pruned minima weigh nothing
    one = found_modes(*args, np.zeros(4), np.zeros(4), std, 10.0, basis, REACH, replace(SETTINGS, max_modes=1), serial)
    assert np.isneginf(one.particle_log_weights(4)).sum() in (1, 3)


def test_a_wider_minimum_weighs_more_at_equal_height():
    """The Laplace mass: sqrt(det Sigma) of each minimum's covariance."""
    d = 3
    narrow, wide = np.eye(d) * 0.1, np.eye(d) * 0.4
    lm = np.array([0.5 * np.linalg.slogdet(c)[1] for c in (narrow, wide)])
    modes = CssModes(
        np.array([0, 1]), (np.array([0]), np.array([1])), lm - np.logaddexp.reduce(lm), np.stack([narrow, wide])
    )
    w = np.exp(modes.particle_log_weights(2))
    np.testing.assert_allclose(w[1] / w[0], 4.0 ** (d / 2))
    mix = modes.mixture(np.array([[1.0, 2, 3], [4, 5, 6]]), np.full(d, 0.5), 0.9)
    np.testing.assert_allclose(mix.means, [[0.9, 1.8, 2.7], [3.6, 4.5, 5.4]])
    np.testing.assert_allclose(mix.covs[1], 0.81 * wide + 0.25 * np.eye(d))


def test_css_descends_the_priors_it_weighs():
    """Under css the one pull is the shape memory's and, with weak evidence, the last estimate's, as the cost weighs them."""
    from types import SimpleNamespace

    from pfseg.tracking.particle_work import FrameWork, _static_priors

    mt = replace(optimiser(), shape_weight=0.5)
    shape_phi, last = np.full((4, 4), 2.0), np.full((4, 4), -1.0)
    work = FrameWork(np.zeros((4, 4)), flow(), None, None, SimpleNamespace(key=SimpleNamespace(evidence=0.75)), 0.0,
                     last_estimate=last)  # fmt: skip
    pulled, anchor = _static_priors(mt, work, shape_phi)
    assert pulled.shape_weight == 0.75  # 0.5 + (1 - 0.75)
    np.testing.assert_allclose(anchor, (0.5 * 2.0 + 0.25 * -1.0) / 0.75)
    # full evidence (no last estimate given): the shape memory alone
    strong = replace(work, last_estimate=None)
    assert _static_priors(mt, strong, shape_phi) == (mt, shape_phi)
