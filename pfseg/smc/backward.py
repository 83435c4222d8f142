"""Backward simulation: smoothed trajectories from the forward particles (Godsill, Doucet & West 2004).

The forward filter leaves, for every time t = 0..T-1 of a chain, particles
``x_t^i`` with normalised filtering weights ``W_t^i``.  A smoothed
trajectory is drawn backwards: ``x~_{T-1} ~ W_{T-1}``, then for t = T-2..0
``x~_t = x_t^i`` with probability proportional to
``W_t^i p(x~_{t+1} | x_t^i)``.  The model enters only through
``log_transition(t, j)``: the (N_t,) log-densities ``log p(x_{t+1}^j | x_t^i)``
of particle j at t+1 from every particle i at t.  Trajectories are index
arrays, so the caller keeps its particles in whatever form it likes.

Three samplers, in the registry :data:`BACKWARD`:

- ``ffbsi``: the exact backward kernel, O(N) per trajectory and step;
  columns of the transition matrix are computed once per distinct ``j``
  and shared by every trajectory through it.
- ``rejection``: draws ``i ~ W_t`` and accepts with probability
  ``p(x~_{t+1} | x_t^i) / bound``, which needs ``log_bound(t)`` with
  ``log p <= log_bound``; after ``max_tries`` rejections a trajectory falls
  back to the exact kernel (Douc, Garivier, Moulines & Olsson 2011), so
  the draws stay exact.
- ``mcmc``: a few independent Metropolis-Hastings moves per step with
  proposal ``i' ~ W_t`` and target ``W_t^i p(x~_{t+1} | x_t^i)``, started from
  the filter's own ancestor of the trajectory's particle (Bunch & Godsill
  2013); it leaves the exact kernel invariant, O(moves) per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class _Columns:
    """Memoised columns ``log p(x_{t+1}^j | x_t^.)`` of one step, and single entries of them."""

    log_transition: object
    t: int
    cache: dict

    def column(self, j):
        if j not in self.cache:
            col = np.asarray(self.log_transition(self.t, int(j)), dtype=float)
            if col.ndim != 1:
                raise ValueError(f"log_transition must return a 1-D array, got shape {col.shape}")
            self.cache[j] = col
        return self.cache[j]


def _normalised(log_w):
    log_w = np.asarray(log_w, dtype=float)
    m = np.max(log_w)
    if not np.isfinite(m):
        raise ValueError("every weight is zero")
    w = np.exp(log_w - m)
    return w / w.sum()


def _check(log_weights, R):
    if len(log_weights) == 0:
        raise ValueError("need at least one time step")
    if R < 1:
        raise ValueError(f"R must be >= 1, got {R}")
    return [_normalised(lw) for lw in log_weights]


def _start(log_weights, R, rng):
    """Normalised weights of every step and the (T, R) paths with their last step drawn from W_{T-1}."""
    Ws = _check(log_weights, R)
    paths = np.empty((len(Ws), R), dtype=np.int64)
    paths[-1] = rng.choice(len(Ws[-1]), size=R, p=Ws[-1])
    return Ws, paths


def _exact_draw(W, col, rng):
    return int(rng.choice(len(W), p=_normalised(np.log(W + 1e-300) + col)))


def ffbsi(log_weights, log_transition, R, rng, **_):
    """Exact backward simulation; returns (T, R) particle indices, one column per trajectory."""
    Ws, paths = _start(log_weights, R, rng)
    T = len(Ws)
    for t in range(T - 2, -1, -1):
        log_w = np.log(Ws[t] + 1e-300)
        # trajectories through the same particle at t+1 share one backward kernel: one draw of them all
        for j in np.unique(paths[t + 1]):
            through = np.flatnonzero(paths[t + 1] == j)
            col = np.asarray(log_transition(t, int(j)), dtype=float)
            paths[t, through] = rng.choice(len(log_w), size=len(through), p=_normalised(log_w + col))
    return paths


def rejection(log_weights, log_transition, R, rng, log_bound=None, max_tries=32, **_):
    """Backward simulation by rejection against ``log_bound(t)``, exact fallback after ``max_tries``."""
    if log_bound is None:
        raise ValueError("the rejection sampler needs log_bound(t) >= every log_transition(t, j)[i]")
    Ws, paths = _start(log_weights, R, rng)
    T = len(Ws)
    for t in range(T - 2, -1, -1):
        cols = _Columns(log_transition, t, {})
        bound = float(log_bound(t))
        cdf = np.cumsum(Ws[t])
        for r in range(R):
            j = paths[t + 1, r]
            for _ in range(max_tries):
                i = min(int(np.searchsorted(cdf, rng.uniform() * cdf[-1], side="right")), len(cdf) - 1)
                if np.log(rng.uniform()) < cols.column(j)[i] - bound:
                    paths[t, r] = i
                    break
            else:
                paths[t, r] = _exact_draw(Ws[t], cols.column(j), rng)
    return paths


def mcmc(log_weights, log_transition, R, rng, ancestors=None, moves=4, **_):
    """Backward simulation by ``moves`` independent Metropolis-Hastings steps per time step.

    ``ancestors[t+1][j]`` is the filter's ancestor at t of particle j at
    t+1, the chain's start (a draw from W_t without it).
    """
    Ws, paths = _start(log_weights, R, rng)
    T = len(Ws)
    for t in range(T - 2, -1, -1):
        cols = _Columns(log_transition, t, {})
        for r in range(R):
            j = paths[t + 1, r]
            col = cols.column(j)
            if ancestors is not None and ancestors[t + 1] is not None and ancestors[t + 1][j] >= 0:
                i = int(ancestors[t + 1][j])
            else:
                i = int(rng.choice(len(Ws[t]), p=Ws[t]))
            # proposal i' ~ W_t: the weights cancel, the ratio is that of the transition densities
            for _ in range(moves):
                proposal = int(rng.choice(len(Ws[t]), p=Ws[t]))
                if np.log(rng.uniform()) < col[proposal] - col[i]:
                    i = proposal
            paths[t, r] = i
    return paths


BACKWARD = {"ffbsi": ffbsi, "rejection": rejection, "mcmc": mcmc}
