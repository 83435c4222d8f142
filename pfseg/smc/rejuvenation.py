"""Rejuvenation of smoothed trajectories by Metropolis-Hastings moves (resample-move, Gilks & Berzuini 2001).

Backward simulation (:mod:`.backward`) can only pick among the states the
forward filter kept: where every forward particle is wrong, the smoothed
draw is the least wrong of them.  A move at time t replaces a trajectory's
state ``x_t`` by a state drawn from a proposal ``q_t(. | x_{t-1}, x_{t+1})``
that depends only on the trajectory's neighbours, and keeps it with the
Metropolis-Hastings probability for the full conditional

    pi_t(x) ∝ g_t(x) f_t(x | x_{t-1}) f_{t+1}(x_{t+1} | x)

of the joint smoothing distribution ``p(x_{0:T-1} | y_{0:T-1})`` (at the
last time the last factor is absent): each move leaves that distribution
invariant, so exact smoothed draws stay exact, and draws that are not move
towards it.  Times in ``fixed`` (a key frame: the given outline) are never
moved.

Trajectories are index arrays into per-time pools of states the model
owns; an accepted proposal is appended to its pool.  Trajectories through
the same ``(x_{t-1}, x_t, x_{t+1})`` share one proposal and one evaluation
of the target (the evaluations are the model's dear part) and each
accepts or rejects it with its own uniform: every trajectory remains a
valid chain, they are only correlated where they coincide already.

Knows nothing of images: the model enters through a :class:`MoveKernel`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Proposal(Protocol):
    """``q_t(. | x_{t-1}, x_{t+1})`` for one pair of neighbours."""

    def sample(self, rng: np.random.Generator):
        """One proposed state."""

    def log_density(self, states) -> np.ndarray:
        """(n,) ``log q_t(x | neighbours)`` of each state (up to one constant shared by all)."""


class MoveKernel(Protocol):
    """The model's side of a move: a proposal and the target's log-density, both given the neighbours."""

    def proposal(self, t: int, previous, following) -> Proposal:
        """The proposal at time t; ``previous`` (None at t = 0) and ``following`` (None at the last time)."""

    def log_target(self, t: int, states, previous, following) -> np.ndarray:
        """(n,) ``log g_t(x) + log f_t(x | previous) + log f_{t+1}(following | x)`` (absent factors left out)."""


@dataclass
class MoveStats:
    """What the moves did: proposals made, and trajectory moves tried and accepted."""

    proposals: int = 0
    tried: int = 0
    accepted: int = 0

    @property
    def acceptance(self) -> float:
        return self.accepted / self.tried if self.tried else 0.0


def rejuvenate(paths, pools, kernel: MoveKernel, rng: np.random.Generator, sweeps=1, fixed=()):
    """Metropolis-Hastings moves on every trajectory at every time, ``sweeps`` passes forwards.

    Parameters
    ----------
    paths : (T, R) int ndarray
        Trajectory r's state at time t is ``pools[t][paths[t, r]]``.
    pools : list of T lists
        The states of each time; proposals that are accepted are appended.
    kernel : MoveKernel
    rng : numpy.random.Generator
    sweeps : int
        Passes over t = 0..T-1; 0 returns the paths unchanged.
    fixed : iterable of int
        Times that are never moved.

    Returns
    -------
    (paths (T, R) int ndarray, MoveStats)
    """
    paths = np.array(paths, dtype=np.int64, copy=True)
    if paths.ndim != 2 or len(pools) != len(paths):
        raise ValueError(f"paths must be (T, R) with one pool per time; got {paths.shape} and {len(pools)} pools")
    if sweeps < 0:
        raise ValueError(f"sweeps must be >= 0, got {sweeps}")
    T = len(paths)
    fixed = {int(t) for t in fixed}
    stats = MoveStats()
    for _ in range(sweeps):
        for t in range(T):
            if t not in fixed:
                _move_time(paths, pools, kernel, rng, t, stats)
    return paths, stats


def _move_time(paths, pools, kernel, rng, t, stats):
    """One move of every trajectory at time t."""
    T, R = paths.shape
    none = np.full(R, -1)
    before = paths[t - 1] if t > 0 else none
    after = paths[t + 1] if t < T - 1 else none
    triples = np.stack([before, paths[t], after], axis=1)
    keys, group = np.unique(triples, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    uniforms = np.log(rng.uniform(size=R))
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(len(keys) + 1))
    for g, (b, current, a) in enumerate(keys):
        previous = pools[t - 1][b] if b >= 0 else None
        following = pools[t + 1][a] if a >= 0 else None
        q = kernel.proposal(t, previous, following)
        proposed = q.sample(rng)
        states = [pools[t][current], proposed]
        log_pi = np.asarray(kernel.log_target(t, states, previous, following), dtype=float)
        log_q = np.asarray(q.log_density(states), dtype=float)
        log_alpha = (log_pi[1] - log_pi[0]) + (log_q[0] - log_q[1])
        members = order[bounds[g] : bounds[g + 1]]
        stats.proposals += 1
        stats.tried += len(members)
        # a NaN ratio (both states impossible) moves nothing; +inf (the current state impossible) moves all
        accept = members[uniforms[members] < np.nan_to_num(log_alpha, nan=-np.inf)]
        if len(accept):
            pools[t].append(proposed)
            paths[t, accept] = len(pools[t]) - 1
            stats.accepted += len(accept)
