"""Metropolis-Hastings rejuvenation against the exact smoothing distribution of a linear-Gaussian model."""

import numpy as np
import pytest

from pfseg.smc.rejuvenation import rejuvenate

from .test_backward import P0, R_OBS, A, Q, kalman_rts, log_normal, simulate

T, R = 12, 2000


class Normal:
    """A Gaussian proposal of scalars."""

    def __init__(self, mean, var):
        self.mean, self.var = mean, var

    def sample(self, rng):
        return float(self.mean + np.sqrt(self.var) * rng.normal())

    def log_density(self, states):
        return log_normal(np.asarray(states, dtype=float), self.mean, self.var)


class LinearGaussianKernel:
    """Moves of x_t from the dynamics' conditional given both neighbours; y_t enters through the MH ratio.

    ``forget_following`` drops the factor f(x_{t+1} | x_t) from the target: a wrong kernel, which
    the checks below must catch.
    """

    def __init__(self, y, forget_following=False):
        self.y, self.forget_following = y, forget_following

    def proposal(self, t, previous, following):
        mean, var = (0.0, P0) if previous is None else (A * previous, Q)
        if following is None:
            return Normal(mean, var)
        precision = 1 / var + A * A / Q
        return Normal((mean / var + A * following / Q) / precision, 1 / precision)

    def log_target(self, t, states, previous, following):
        x = np.asarray(states, dtype=float)
        lp = log_normal(self.y[t], x, R_OBS)
        lp = lp + (log_normal(x, 0.0, P0) if previous is None else log_normal(x, A * previous, Q))
        if following is not None and not self.forget_following:
            lp = lp + log_normal(following, A * x, Q)
        return lp


def exact_draws(y, n, rng):
    """(T, n) exact draws of p(x_{0:T-1} | y): Kalman filter, then Gaussian backward sampling."""
    m, p, _, _ = kalman_rts(y)
    x = np.empty((len(y), n))
    x[-1] = m[-1] + np.sqrt(p[-1]) * rng.normal(size=n)
    for t in range(len(y) - 2, -1, -1):
        g = p[t] * A / (A * A * p[t] + Q)
        x[t] = m[t] + g * (x[t + 1] - A * m[t]) + np.sqrt(p[t] - g * A * p[t]) * rng.normal(size=n)
    return x


def lag_one_covariance(y):
    """Exact Cov(x_t, x_{t+1} | y) for t = 0..T-2."""
    m, p, _, ps = kalman_rts(y)
    return np.array([p[t] * A / (A * A * p[t] + Q) * ps[t + 1] for t in range(len(y) - 1)])


def as_pools(x):
    """Every trajectory's own state in the pools: paths (T, R) and T lists."""
    return np.tile(np.arange(x.shape[1]), (len(x), 1)), [list(row) for row in x]


def states_of(paths, pools):
    return np.array([[pools[t][i] for i in paths[t]] for t in range(len(paths))])


def check_smoothing_distribution(x, y, slack=1.0):
    """Means, variances and lag-1 covariances of (T, R) draws within Monte Carlo error of the exact ones."""
    _, _, ms, ps = kalman_rts(y)
    n = x.shape[1]
    z = (x.mean(axis=1) - ms) / np.sqrt(ps / n)
    assert np.abs(z).max() < 4.0 * slack, np.round(z, 2)
    ratio = x.var(axis=1, ddof=1) / ps
    assert np.abs(ratio - 1).max() < 0.15 * slack, np.round(ratio, 3)
    lag = np.mean((x[:-1] - x[:-1].mean(axis=1, keepdims=True)) * (x[1:] - x[1:].mean(axis=1, keepdims=True)), axis=1)
    exact = lag_one_covariance(y)
    assert np.abs(lag - exact).max() < 0.15 * slack * np.sqrt(ps[:-1] * ps[1:]).max(), np.round(lag - exact, 3)


@pytest.fixture(scope="module")
def y():
    return simulate(T, np.random.default_rng(3))


def test_exact_draws_are_exact(y):
    """The reference itself: Gaussian backward sampling gives the RTS moments."""
    check_smoothing_distribution(exact_draws(y, R, np.random.default_rng(0)), y)


def test_moves_keep_the_smoothing_distribution(y):
    """Exact draws moved by two sweeps are still exact draws (marginals and lag-1 covariance), and moves happen."""
    paths, pools = as_pools(exact_draws(y, R, np.random.default_rng(1)))
    moved, stats = rejuvenate(paths, pools, LinearGaussianKernel(y), np.random.default_rng(2), sweeps=2)
    assert 0.3 < stats.acceptance < 0.95, stats
    check_smoothing_distribution(states_of(moved, pools), y)


def test_moves_reach_the_smoothing_distribution_from_the_filter(y):
    """Every trajectory starts at the filter's means (the forward answer); after 20 sweeps the draws are exact.

    At the start all trajectories share one state per time, so they share proposals: the grouping and the
    per-trajectory acceptance are exercised too.  Trajectories that shared proposals stay correlated for a
    while, so the limits are 1.5 times wider (300 trajectories: measured |z| <= 1.7, variance ratio 0.81-1.12).
    """
    m, _, ms, ps = kalman_rts(y)
    assert np.abs(m - ms).max() > 4 * np.sqrt(ps / 300).max()  # the start is measurably wrong
    paths = np.zeros((T, 300), dtype=np.int64)
    pools = [[float(v)] for v in m]
    moved, _ = rejuvenate(paths, pools, LinearGaussianKernel(y), np.random.default_rng(4), sweeps=20)
    check_smoothing_distribution(states_of(moved, pools), y, slack=1.5)


def test_the_check_catches_a_wrong_target(y):
    """Power: the same moves without the factor f(x_{t+1} | x_t) drift away from the smoothing distribution."""
    paths, pools = as_pools(exact_draws(y, 1000, np.random.default_rng(1)))
    moved, _ = rejuvenate(
        paths, pools, LinearGaussianKernel(y, forget_following=True), np.random.default_rng(2), sweeps=3
    )
    with pytest.raises(AssertionError):
        check_smoothing_distribution(states_of(moved, pools), y)


def test_fixed_times_stay_and_runs_are_reproducible(y):
    x = exact_draws(y, 50, np.random.default_rng(5))
    runs = []
    for _ in range(2):
        paths, pools = as_pools(x)
        moved, _ = rejuvenate(paths, pools, LinearGaussianKernel(y), np.random.default_rng(6), sweeps=3, fixed=[0, 7])
        runs.append(states_of(moved, pools))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0][[0, 7]], x[[0, 7]])
    assert (runs[0][3] != x[3]).any()
    paths, pools = as_pools(x)
    same, stats = rejuvenate(paths, pools, LinearGaussianKernel(y), np.random.default_rng(6), sweeps=0)
    np.testing.assert_array_equal(same, paths)
    assert stats.tried == 0 and stats.acceptance == 0.0


def test_bad_arguments_are_refused(y):
    with pytest.raises(ValueError, match="one pool per time"):
        rejuvenate(np.zeros((3, 2), dtype=int), [[0.0]] * 2, LinearGaussianKernel(y), np.random.default_rng(0))
    with pytest.raises(ValueError, match="sweeps"):
        rejuvenate(np.zeros((3, 2), dtype=int), [[0.0]] * 3, LinearGaussianKernel(y), np.random.default_rng(0), -1)
