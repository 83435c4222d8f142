"""Backward simulation against the exact answer of a linear-Gaussian model (Kalman filter + RTS smoother)."""

import numpy as np
import pytest

from pfseg.smc import RESAMPLING, Weights
from pfseg.smc.backward import BACKWARD

A, Q, R_OBS, P0 = 0.9, 0.5, 1.0, 2.0  # x_t = A x_{t-1} + N(0, Q), y_t = x_t + N(0, R_OBS), x_0 ~ N(0, P0)


def simulate(T, rng):
    x = np.empty(T)
    x[0] = rng.normal(0, np.sqrt(P0))
    for t in range(1, T):
        x[t] = A * x[t - 1] + rng.normal(0, np.sqrt(Q))
    return x + rng.normal(0, np.sqrt(R_OBS), T)


def kalman_rts(y):
    """Exact filtering and smoothing means and variances."""
    T = len(y)
    m_pred, p_pred, m, p = np.empty(T), np.empty(T), np.empty(T), np.empty(T)
    for t in range(T):
        m_pred[t], p_pred[t] = (0.0, P0) if t == 0 else (A * m[t - 1], A * A * p[t - 1] + Q)
        k = p_pred[t] / (p_pred[t] + R_OBS)
        m[t], p[t] = m_pred[t] + k * (y[t] - m_pred[t]), (1 - k) * p_pred[t]
    ms, ps = m.copy(), p.copy()
    for t in range(T - 2, -1, -1):
        g = p[t] * A / p_pred[t + 1]
        ms[t] = m[t] + g * (ms[t + 1] - m_pred[t + 1])
        ps[t] = p[t] + g * g * (ps[t + 1] - p_pred[t + 1])
    return m, p, ms, ps


def log_normal(x, mean, var):
    return -0.5 * (np.log(2 * np.pi * var) + (x - mean) ** 2 / var)


def bootstrap_filter(y, N, rng):
    """Particles, their log-weights (before resampling) and ancestors at every step."""
    xs, lws, ancestors = [], [], [None]
    x = rng.normal(0, np.sqrt(P0), N)
    for t in range(len(y)):
        if t > 0:
            a = RESAMPLING["systematic"](Weights(lws[-1]).W, N, rng)
            x = A * xs[-1][a] + rng.normal(0, np.sqrt(Q), N)
            ancestors.append(a)
        xs.append(x)
        lws.append(log_normal(y[t], x, R_OBS))
    return xs, lws, ancestors


REPLICAS = 20


@pytest.fixture(scope="module")
def observations():
    return simulate(25, np.random.default_rng(11))


def run(y, method, seed, N=500, R=200):
    """One filter (N particles) + backward simulation (R trajectories): the (T, R) smoothed draws."""
    rng = np.random.default_rng(seed)
    xs, lws, ancestors = bootstrap_filter(y, N, rng)

    def log_transition(t, j):
        return log_normal(xs[t + 1][j], A * xs[t], Q)

    paths = BACKWARD[method](
        lws, log_transition, R, rng, log_bound=lambda t: -0.5 * np.log(2 * np.pi * Q), ancestors=ancestors
    )
    return np.array([xs[t][paths[t]] for t in range(len(y))])


@pytest.mark.parametrize("method", list(BACKWARD))
def test_smoothed_means_match_rts_within_monte_carlo_error(observations, method):
    """N = 500, R = 200: a run's smoothed means are within 3 Monte Carlo standard errors of RTS at every step.

    The Monte Carlo standard error of one run is measured, not assumed:
    the spread of the means over independent runs (the R trajectories
    share one particle set, so they vary more than R independent draws).
    The mean over the runs must also be within a few of its own standard
    errors (sd / sqrt(runs)) of RTS: no bias.
    """
    from scipy import stats

    _, _, ms, ps = kalman_rts(observations)
    runs = [run(observations, method, seed) for seed in range(REPLICAS)]
    means = np.array([d.mean(axis=1) for d in runs])  # (runs, T)
    se_run = means.std(axis=0, ddof=1)
    # within 3 se at every one of the T (correlated) steps: an exact sampler's run misses that by chance
    # about one time in 13 here (measured: 18-19 of 20 runs pass), so at least 16 of the 20 must pass
    # (binomial tail 4 % at that rate), and 99 % of all (run, step) pairs
    within = np.abs(means - ms) < 3 * se_run
    assert within.all(axis=1).sum() >= 16, within.all(axis=1)
    assert within.mean() > 0.99
    # no bias: the mean over runs is within the t quantile of its estimated standard error,
    # family-wise 5 % over the T steps (t with runs - 1 degrees of freedom, Bonferroni)
    z_mean = (means.mean(axis=0) - ms) / (se_run / np.sqrt(REPLICAS))
    limit = stats.t.ppf(1 - 0.05 / (2 * len(ms)), REPLICAS - 1)
    assert np.abs(z_mean).max() < limit, np.round(z_mean, 2)
    # and the Monte Carlo error is what it should be: the same order as R exact draws would give
    assert np.all(se_run < 3 * np.sqrt(ps / 200))
    # the spread too: the variance of the draws is close to the RTS variance
    ratio = np.mean([d.var(axis=1, ddof=1) for d in runs], axis=0) / ps
    assert 0.8 < ratio.min() and ratio.max() < 1.25, np.round(ratio, 2)


def test_smoother_differs_from_filter_where_later_data_tell():
    """Sanity: the exact smoothed means are not the filtered ones, so the test above can tell them apart."""
    rng = np.random.default_rng(11)
    y = simulate(40, rng)
    m, p, ms, ps = kalman_rts(y)
    assert np.abs(m[:-1] - ms[:-1]).max() > 3 * np.sqrt(ps[:-1] / 200).max()


def test_backward_draws_are_reproducible_and_validated(observations):
    for method in BACKWARD:
        np.testing.assert_array_equal(
            run(observations, method, 5, N=50, R=20), run(observations, method, 5, N=50, R=20)
        )
    with pytest.raises(ValueError, match="R must be"):
        BACKWARD["ffbsi"]([np.zeros(3)], lambda t, j: np.zeros(3), 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="log_bound"):
        BACKWARD["rejection"]([np.zeros(3)] * 2, lambda t, j: np.zeros(3), 2, np.random.default_rng(0))
