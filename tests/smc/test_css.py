"""Covariance scaled sampling: the Hessian, the regularised covariance, the mixture and its importance weights."""

import numpy as np
import pytest

from pfseg.smc.css import GaussianMixture, covariance_from_hessian, equal_volume_spherical_std, hessian


def test_hessian_of_a_quadratic_is_recovered():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5))
    H_true = A @ A.T + np.eye(5)
    x0 = rng.normal(size=5)
    b = rng.normal(size=5)

    def cost(X):
        return 0.5 * np.einsum("ni,ij,nj->n", X - x0, H_true, X - x0) + (X - x0) @ b + 3.0

    steps = [0.5, 0.1, 1.0, 0.2, 0.7]
    np.testing.assert_allclose(hessian(cost, x0 + 0.3, steps), H_true, atol=1e-9)
    np.testing.assert_allclose(hessian(cost, x0 + 0.3, steps, "forward"), H_true, atol=1e-8)

    # and of a smooth non-quadratic cost, to the schemes' orders
    def smooth(X):
        return np.cos(X).sum(axis=1) + X[:, 0] * X[:, 1] ** 2

    x = np.array([0.3, -0.5, 1.0])
    want = np.diag(-np.cos(x)) + np.array([[0, 2 * x[1], 0], [2 * x[1], 2 * x[0], 0], [0, 0, 0]])
    np.testing.assert_allclose(hessian(smooth, x, 1e-3), want, atol=1e-5)
    np.testing.assert_allclose(hessian(smooth, x, 1e-4, "forward"), want, atol=1e-3)
    with pytest.raises(ValueError, match="steps must be positive"):
        hessian(cost, x0, 0.0)


def test_covariance_floor_bounds_flat_and_concave_directions():
    H = np.diag([4.0, 0.0, -2.0])
    cov = covariance_from_hessian(H, floor=0.01)
    np.testing.assert_allclose(np.diag(cov), [0.25, 100.0, 100.0])
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_mixture_samples_have_the_inflated_moments():
    rng = np.random.default_rng(1)
    cov = np.array([[2.0, 0.6], [0.6, 0.5]])
    mix = GaussianMixture(np.array([[1.0, -1.0], [5.0, 5.0]]), np.stack([cov, np.eye(2)]), np.log([0.75, 0.25]))
    x, modes = mix.sample(40000, 2.0, rng)
    assert abs((modes == 0).mean() - 0.75) < 0.01
    np.testing.assert_allclose(np.cov(x[modes == 0].T), 4 * cov, rtol=0.05)
    np.testing.assert_allclose(x[modes == 1].mean(axis=0), [5, 5], atol=0.05)
    pruned = mix.pruned(1)
    assert len(pruned.log_weights) == 1 and pruned.weights[0] == pytest.approx(1.0)
    # densities: the mixture integrates to one (a 2-D grid sum)
    g = np.linspace(-15, 20, 351)
    X = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    assert np.exp(mix.log_density(X, 2.0)).sum() * (g[1] - g[0]) ** 2 == pytest.approx(1.0, abs=1e-3)


def test_importance_weights_p_over_q_correct_a_mixture_proposal_on_a_1d_toy():
    """Target p(m, x) = W_m N(x; a_m, 1); proposal q(m, x) = W_m N(x; a_m, s^2 c_m): E_p[x] = sum W_m a_m."""
    rng = np.random.default_rng(2)
    W, a, c = np.array([0.3, 0.7]), np.array([-2.0, 3.0]), np.array([0.5, 2.0])
    mix = GaussianMixture(a[:, None], c[:, None, None], np.log(W))
    x, modes = mix.sample(200000, 4.0, rng)
    log_p = np.log(W[modes]) - 0.5 * (x[:, 0] - a[modes]) ** 2 - 0.5 * np.log(2 * np.pi)
    log_w = log_p - mix.log_density(x, 4.0, modes)
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    assert np.sum(w * x[:, 0]) == pytest.approx(W @ a, abs=0.03)
    assert np.sum(w * x[:, 0] ** 2) == pytest.approx(W @ (a**2 + 1), abs=0.1)
    # without the correction the inflated proposal is far too wide
    assert np.mean(x[:, 0] ** 2) > 3 * (W @ (a**2 + 1))


def test_equal_volume_spherical_noise():
    cov = np.diag([4.0, 1.0, 0.25])
    s = equal_volume_spherical_std(cov, 2.0)
    assert np.linalg.det(np.eye(3) * s**2) == pytest.approx(np.linalg.det(4 * cov))
