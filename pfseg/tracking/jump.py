"""Frame modes: which model explains a particle's frame, switched as a Markov chain (a jump-Markov particle filter).

Each particle carries, beside its contour and velocity, a discrete mode
``m`` (Doucet, Gordon & Krishnamurthy 2001: the discrete part of a
jump-Markov system sampled per particle, the continuous part here
PF-MT's):

- ``seen``: the frame shows the object; the likelihood is today's,
  ``exp(-cost / sigma_obs^2)`` of the mode-tracked contour;
- ``lit``: the frame shows the object under a light that changed; the
  same cost on the frame seen through the cloud's illumination fields,
  plus the fields' penalty measured at the key frame
  (:mod:`pfseg.tracking.lit`);
- ``absent``: the frame shows no object; the window is scored as
  background alone (every pixel outside: the region energy of an empty
  contour), and the contour the particle carries is the dynamics' (it is
  where the object would come back);
- ``outlier``: the frame is not explained; a flat likelihood, the same for
  every particle, and the contour carried by the dynamics.

The modes are switched by a Markov chain, ``P(m_t = b | m_{t-1} = a)``
(:class:`Switching`).  The discrete mode is drawn from its optimal
proposal, which costs nothing extra since the ``absent`` and ``outlier``
likelihoods are one number per frame: every particle is mode-tracked as
``seen``, its weight gains the predictive likelihood ``sum_b P(b | a_i)
l_b(i)``, and its new mode is drawn from ``P(b | a_i) l_b(i)`` normalised
(:func:`predictive`).  A frame's share of a mode is the weighted mean of
those posteriors (Rao-Blackwellised); a frame whose ``absent`` share is
above one half is an empty mask.

The prior terms belong to a particle's contour whichever mode explains
the frame: under ``seen`` they are today's (the mode-tracking residual,
the shape memory at the believed size, the last estimate's pull) of the
mode-tracked contour; under ``absent`` and ``outlier`` those of the
contour the dynamics carried it to, which was not moved (no residual).  So
a ``seen`` particle that shrank to nothing on a frame with no object pays
the residual and the shape memory's whole believed size, and ``absent``
takes the frame, while on a frame that shows the object ``seen`` wins by
the evidence its contour explains, less what moving there cost.  No
further complexity penalty is put between ``seen`` and ``absent``: the
prior terms are what the marginal likelihood's Occam factor is in a
particle filter (a contour fitted to noise pays for its distance from the
prior contour).

What the chain's probabilities and the outlier level are, and why, is in
docs/method.md ("Frame modes").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("seen", "lit", "absent", "outlier")
SEEN, LIT, ABSENT, OUTLIER = 0, 1, 2, 3

# tracker.frame_modes: the modes a particle may take (seen alone is the filter without switching)
MODE_SETS = {
    "jump": ("seen", "lit", "absent", "outlier"),
    "lit": ("seen", "lit", "absent"),
    "outlier": ("seen", "absent", "outlier"),
    "absent": ("seen", "absent"),
    "seen": ("seen",),
}

# the prior probability per frame that a frame's mode changes to another one: a structure ends, an object
# leaves or comes back, a frame fails, about once in fifty frames; it is what a mode must gain in likelihood
# to be taken (log 50 = 3.9 nats)
SWITCH_PRIOR = 0.02

# an absent share above this makes the frame's estimate an empty mask
ABSENT_SHARE = 0.5


@dataclass(frozen=True)
class Switching:
    """The Markov chain of the frame modes: ``log_p[a, b] = log P(m_t = b | m_{t-1} = a)`` over :data:`MODES`.

    A mode left out of the set has probability 0 (log -inf) to be entered;
    leaving a mode, each other mode of the set is entered with probability
    :data:`SWITCH_PRIOR`.
    """

    log_p: np.ndarray  # (M, M)
    modes: tuple

    @classmethod
    def of(cls, names: tuple, switch=SWITCH_PRIOR) -> Switching:
        unknown = [n for n in names if n not in MODES]
        if unknown or "seen" not in names:
            raise ValueError(f"frame modes must include seen and come from {MODES}, got {names}")
        on = np.array([m in names for m in MODES])
        p = np.tile(np.where(on, switch, 0.0), (len(MODES), 1))
        np.fill_diagonal(p, 0.0)
        np.fill_diagonal(p, 1.0 - p.sum(axis=1))
        with np.errstate(divide="ignore"):
            return cls(np.log(p), tuple(names))

    @property
    def switching(self) -> bool:
        """Whether any mode but ``seen`` can be taken."""
        return len(self.modes) > 1


@dataclass(frozen=True)
class ModeLevels:
    """The likelihoods of the modes that do not depend on the contour, as costs (the units of ``energy``).

    ``absent`` is the region energy of the window with no object in it;
    ``outlier`` the flat level: what the frames so far cost per pixel at
    their best, times the window's pixels, plus the key contour's margin over
    an empty one (a frame less like the frames before it than the object is
    unlike its background).  ``held`` is what the pixels the seen frame
    holds (an occluder's, :mod:`pfseg.tracking.occlusion`) cost with no
    contour: held, they count for no contour, so the ``seen`` costs leave
    them out, but the ``lit`` frame may explain them; every mode is scored
    over the whole window, so ``seen`` pays them at that level (and
    ``absent``'s level includes them).
    """

    absent: float
    outlier: float
    held: float = 0.0


@dataclass(frozen=True)
class Posterior:
    """One step's modes: each particle's log predictive likelihood and its posterior over :data:`MODES`."""

    log_increment: np.ndarray  # (N,) log sum_b P(b | a_i) l_b(i)
    probabilities: np.ndarray  # (N, M) P(m_t = b | a_i, Y_t), rows summing to 1

    def shares(self, W: np.ndarray) -> np.ndarray:
        """(M,) the frame's share of each mode: the posteriors' mean under the normalised weights ``W``."""
        return np.asarray(W, dtype=float) @ self.probabilities

    def drawn(self, rng: np.random.Generator) -> np.ndarray:
        """(N,) each particle's new mode, drawn from its posterior (one uniform per particle)."""
        cdf = np.cumsum(self.probabilities, axis=1)
        u = rng.random(len(cdf))[:, None] * cdf[:, -1:]
        return np.minimum((u > cdf).sum(axis=1), len(MODES) - 1).astype(np.int8)


def lit_explained(shares) -> bool:
    """Whether ``lit`` explained more of a frame than ``seen`` (``shares`` (M,) its mode shares, or None)."""
    return shares is not None and bool(shares[LIT] > shares[SEEN])


def mode_costs(seen: np.ndarray, carried: np.ndarray, levels: ModeLevels, lit=None) -> np.ndarray:
    """(N, M) each particle's cost under each of :data:`MODES`.

    ``seen`` (N,) is each particle's step-3 cost of its mode-tracked
    contour; ``carried`` (N,) the prior terms of the contour the dynamics
    carried it to (the shape memory's and the last estimate's, no
    residual: it was not moved), which an ``absent`` or ``outlier``
    particle keeps; ``levels`` the frame's image terms of those two modes;
    ``lit`` (N,) each particle's cost on the lit frame with the lit
    penalty, or None (the mode is not taken: an infinite cost).
    """
    seen, carried = np.asarray(seen, dtype=float), np.asarray(carried, dtype=float)
    if seen.shape != carried.shape:
        raise ValueError(f"seen and carried must have one entry per particle, got {seen.shape} and {carried.shape}")
    costs = np.empty((len(seen), len(MODES)))
    costs[:, SEEN] = seen + levels.held
    costs[:, LIT] = np.inf if lit is None else np.asarray(lit, dtype=float)
    costs[:, ABSENT] = levels.absent + carried
    costs[:, OUTLIER] = levels.outlier + carried
    return costs


def predictive(previous: np.ndarray, costs: np.ndarray, switching: Switching, scale: float) -> Posterior:
    """Each particle's mode posterior and the log-likelihood its weight gains (a :class:`Posterior`).

    Parameters
    ----------
    previous : (N,) int
        Each particle's mode in the last frame (an index into :data:`MODES`).
    costs : (N, M) float
        Each particle's cost under each mode (:func:`mode_costs`).
    switching : Switching
    scale : float
        sigma_obs^2: a cost ``c`` is the log-likelihood ``-c / scale``.
    """
    costs = np.asarray(costs, dtype=float)
    previous = np.asarray(previous, dtype=np.int64)
    if costs.shape != (len(previous), len(MODES)):
        raise ValueError(
            f"costs must be (N, {len(MODES)}) with one row per particle, got {costs.shape} for {len(previous)} particles"
        )
    if not scale > 0:
        raise ValueError(f"scale must be > 0, got {scale}")
    joint = switching.log_p[previous] - costs / scale
    top = joint.max(axis=1, keepdims=True)
    total = top[:, 0] + np.log(np.exp(joint - top).sum(axis=1))
    return Posterior(total, np.exp(joint - total[:, None]))
