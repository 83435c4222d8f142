"""The state model of a particle tracker: its layout, its Gauss-Markov dynamics, their density (docs/method.md).

One owner for what a particle's basis state ``v`` is and how it moves, used
by the filter (:class:`~pfseg.tracking.particle.ParticleTracker` samples
it) and by the smoother (:mod:`pfseg.smoothing.transition` evaluates its
density), so a state component added here works in both.

The dynamics are ``v_t = a_t * v_{t-1} + n_t``, ``n_t ~ N(0, diag(std_t^2))``
in the effective basis; ``a_t`` and ``std_t`` are the run's (``ar_coef``;
the key frame's noise scales) unless the filter measured them for the step
(the translation's persistence and, behind an occluder, its innovation:
``tracker.motion: measured``).  The model saves itself as plain JSON values
in the particle history and loads from them.

Knows nothing of images or config files.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..smc.gaussian import log_diagonal_normal, log_diagonal_peak
from .bases import AffineBasis, DeformBasis
from .motion import MAX_HIDDEN, Persistence

BASES = {"deform": DeformBasis, "affine": AffineBasis}
# the smallest noise std a density is evaluated with (pixels, or affine fractions)
MIN_STD = 1e-6


@dataclass(frozen=True)
class StepDynamics:
    """One step's dynamics: AR coefficients ``a`` (d,) and noise std ``std`` (d,)."""

    a: np.ndarray
    std: np.ndarray

    def sample(self, v, rng: np.random.Generator):
        """``a * v + n`` for the states ``v`` (N, d): the state-transition prior."""
        v = np.asarray(v, dtype=float)
        return self.a * v + rng.normal(size=v.shape) * self.std

    def log_density(self, following, previous):
        """(N_previous, N_following) matrix of ``log N(following_j; a previous_i, diag(std^2))``.

        A component without noise (std 0: the config allows it) is given ``MIN_STD``: the density of a
        point mass would be NaN for every pair, and the smoother would weigh nothing.
        """
        following, previous = np.asarray(following, dtype=float), np.asarray(previous, dtype=float)
        std = np.maximum(self.std, MIN_STD)
        return log_diagonal_normal(following[None, :, :], self.a * previous[:, None, :], std)


@dataclass(frozen=True)
class Run:
    """What a key frame fixes for the run it starts: the dynamics' noise std (d,) and the likelihood scale."""

    noise_std: np.ndarray
    scale: float


@dataclass
class GaussMarkovModel:
    """A tracker's state layout (its basis) and the Gauss-Markov dynamics of every run and step.

    Parameters
    ----------
    basis : DeformBasis or AffineBasis
        The state layout: ``basis.dim`` components, ``basis.translation`` the
        translation's slice, and how a state moves a contour.
    ar_coef : float
        The run's AR coefficient of every component.
    reach : float
        How far (pixels) the level sets of the particles extend.
    mode_tracking : bool
        Whether the filter mode-tracked the residual after each move.
    """

    basis: DeformBasis | AffineBasis
    ar_coef: float
    reach: float
    mode_tracking: bool = True
    runs: dict[int, Run] = field(default_factory=dict)
    # per frame index, what the filter measured for the step into it (the rest is the run's)
    ar: dict[int, np.ndarray] = field(default_factory=dict)
    std: dict[int, np.ndarray] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        return int(self.basis.dim)

    @property
    def translation(self) -> slice:
        return self.basis.translation

    def add_run(self, key: int, noise_std, scale: float):
        self.runs[int(key)] = Run(np.asarray(noise_std, dtype=float), float(scale))

    def record(self, index: int, step: StepDynamics):
        """The dynamics the filter used to reach frame ``index`` (the smoother evaluates the same)."""
        self.ar[int(index)] = np.asarray(step.a, dtype=float)
        self.std[int(index)] = np.asarray(step.std, dtype=float)

    def run_step(self, key: int) -> StepDynamics:
        """The run's own dynamics: ``ar_coef`` everywhere and the key frame's noise."""
        return StepDynamics(np.full(self.dim, self.ar_coef), self.runs[int(key)].noise_std)

    def step(self, index: int, key: int) -> StepDynamics:
        """The dynamics into frame ``index`` of the run from ``key``: recorded, or the run's."""
        run = self.run_step(key)
        return StepDynamics(self.ar.get(int(index), run.a), self.std.get(int(index), run.std))

    def measured_step(self, noise_std, motion: Persistence, hidden: float, translation_noise: float) -> StepDynamics:
        """The step's dynamics with the translation's persistence and, while the object is hidden, its noise measured.

        ``motion`` is what the estimates showed of the translation
        (:class:`~pfseg.tracking.motion.Persistence`); ``hidden`` the share of
        the last estimate's outline an occluder hid.  Where the image shows
        the object, mode tracking corrects the pose and the configured
        translation noise covers sudden turns.  Where an occluder hides it,
        nothing corrects the cloud: drawn with that noise it spreads along
        the occluder, the particles that stray out of it are the only ones
        charged, and the cloud's velocity is shaped by that alone (the
        occluder kind's development seeds lost the object behind the bar this
        way).  There the translation's innovation is the one measured from
        the seen track.
        """
        a = np.full(self.dim, self.ar_coef)
        a[self.translation] = motion.coefficient(self.ar_coef, translation_noise)
        std = np.asarray(noise_std, dtype=float)
        if hidden > MAX_HIDDEN:
            std = std.copy()
            std[self.translation] = motion.innovation_std(a[self.translation][0], translation_noise)
        return StepDynamics(a, std)

    def log_bound(self, key: int) -> float:
        """An upper bound of the dynamics' density over a run: the highest of its steps' Gaussian peaks."""
        stds = [self.runs[int(key)].noise_std, *self.std.values()]
        return max(log_diagonal_peak(np.maximum(std, MIN_STD)) for std in stds)

    # --- saved with the particle history, as plain JSON values --------------------------------------------

    def to_dict(self) -> dict:
        return {
            "basis": self.basis.name,
            "K": getattr(self.basis, "K", None),
            "interpolation": getattr(self.basis, "interpolation", None),
            "ar_coef": float(self.ar_coef),
            "reach": float(self.reach),
            "mode_tracking": bool(self.mode_tracking),
            "keys": {str(k): {"noise_std": _floats(r.noise_std), "scale": r.scale} for k, r in self.runs.items()},
            "ar": {str(i): _floats(a) for i, a in self.ar.items()},
            "std": {str(i): _floats(std) for i, std in self.std.items()},
        }

    @classmethod
    def from_dict(cls, data: dict) -> GaussMarkovModel:
        """The model :meth:`to_dict` saved; ValueError where a part is missing."""
        if not data.get("keys"):
            raise ValueError("the particle history holds no transition model (written by an older pfseg?)")
        name = data.get("basis")
        if name not in BASES:
            raise ValueError(f"unknown basis {name!r} in the particle history; expected one of {list(BASES)}")
        try:
            basis = DeformBasis(int(data["K"]), data["interpolation"]) if name == "deform" else AffineBasis()
            model = cls(
                basis, float(data["ar_coef"]), float(data.get("reach", 7.0)), bool(data.get("mode_tracking", True))
            )
            for k, run in data["keys"].items():
                model.add_run(int(k), run["noise_std"], run["scale"])
        except (KeyError, TypeError) as exc:
            raise ValueError(
                f"the particle history's transition model lacks {exc} (written by an older pfseg?)"
            ) from None
        model.ar = {int(i): np.asarray(a, dtype=float) for i, a in data.get("ar", {}).items()}
        model.std = {int(i): np.asarray(std, dtype=float) for i, std in data.get("std", {}).items()}
        return model


def _floats(x) -> list:
    return [float(v) for v in np.asarray(x).ravel()]
