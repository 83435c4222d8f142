"""Log-weights: normalised with log-sum-exp, with the effective sample size."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Weights:
    """Immutable log-weights of N particles.

    Parameters
    ----------
    lw : (N,) ndarray
        Unnormalised log-weights; -inf marks a particle of weight zero.
    """

    lw: np.ndarray

    def __post_init__(self):
        lw = np.asarray(self.lw, dtype=float)
        if lw.ndim != 1 or len(lw) == 0:
            raise ValueError(f"lw must be a non-empty 1-D array, got shape {lw.shape}")
        if np.isnan(lw).any() or np.isposinf(lw).any():
            raise ValueError("lw must not hold NaN or +inf")
        if not np.isfinite(lw).any():
            raise ValueError("all weights are zero (every log-weight is -inf)")
        lw.setflags(write=False)
        object.__setattr__(self, "lw", lw)

    @classmethod
    def uniform(cls, n: int) -> Weights:
        return cls(np.zeros(n))

    def __len__(self):
        return len(self.lw)

    @property
    def log_norm(self) -> float:
        """log sum exp(lw)."""
        m = self.lw.max()
        return float(m + np.log(np.exp(self.lw - m).sum()))

    @property
    def W(self) -> np.ndarray:
        """Normalised weights, summing to one."""
        return np.exp(self.lw - self.log_norm)

    @property
    def ESS(self) -> float:
        """Effective sample size 1 / sum W^2, in [1, N]."""
        return float(1.0 / np.sum(self.W**2))

    def add(self, delta) -> Weights:
        """Weights multiplied by exp(delta)."""
        return Weights(self.lw + np.asarray(delta, dtype=float))

    def normalised(self) -> Weights:
        """The same weights with log-sum-exp zero (keeps values bounded over many frames)."""
        return Weights(self.lw - self.log_norm)
