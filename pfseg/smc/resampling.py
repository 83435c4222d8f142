"""Resampling schemes: pure functions ``(W, M, rng) -> ancestor indices``, in a registry.

``W`` are normalised weights (N,), ``M`` the number of draws, ``rng`` a
``numpy.random.Generator``.  Every scheme is unbiased: the expected number
of copies of particle i is ``M * W[i]``.
"""

from __future__ import annotations

import numpy as np

from .weights import Weights


def _check(W, M):
    W = np.asarray(W, dtype=float)
    if W.ndim != 1 or len(W) == 0:
        raise ValueError(f"W must be a non-empty 1-D array, got shape {W.shape}")
    if (W < 0).any() or not np.isclose(W.sum(), 1.0, atol=1e-8):
        raise ValueError(f"W must be non-negative and sum to 1, got sum {W.sum()}")
    if M < 1:
        raise ValueError(f"M must be >= 1, got {M}")
    return W


def _inverse_cdf(su, W):
    """Indices of sorted uniforms ``su`` under the cumulative weights."""
    cdf = np.cumsum(W)
    cdf[-1] = 1.0  # guard against round-off leaving the last bin short
    return np.searchsorted(cdf, su, side="right").clip(max=len(W) - 1)


def multinomial(W, M, rng):
    W = _check(W, M)
    return _inverse_cdf(np.sort(rng.uniform(size=M)), W)


def stratified(W, M, rng):
    W = _check(W, M)
    return _inverse_cdf((np.arange(M) + rng.uniform(size=M)) / M, W)


def systematic(W, M, rng):
    W = _check(W, M)
    return _inverse_cdf((np.arange(M) + rng.uniform()) / M, W)


def residual(W, M, rng):
    W = _check(W, M)
    counts = np.floor(M * W).astype(int)
    deterministic = np.repeat(np.arange(len(W)), counts)
    rest = M - counts.sum()
    if rest == 0:
        return deterministic
    leftover = M * W - counts
    leftover /= leftover.sum()
    return np.sort(np.concatenate([deterministic, multinomial(leftover, rest, rng)]))


RESAMPLING = {"systematic": systematic, "stratified": stratified, "residual": residual, "multinomial": multinomial}


def resample_if_needed(weights: Weights, threshold: float, scheme: str, rng):
    """Ancestors and new weights: resample when ESS < threshold * N, else identity.

    Returns
    -------
    ancestors : (N,) int ndarray
    weights : Weights
        Uniform after resampling, the old (normalised) weights otherwise.
    resampled : bool
    """
    n = len(weights)
    if weights.ESS < threshold * n:
        return RESAMPLING[scheme](weights.W, n, rng), Weights.uniform(n), True
    return np.arange(n), weights.normalised(), False
