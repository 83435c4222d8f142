"""The interface every tracker offers, its phase timer, and the level-set flow a config asks for."""

from __future__ import annotations

import abc
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np

from ..config import Config
from ..levelset import Flow
from ..smc import ParticleHistory


class PhaseTimer:
    """Seconds spent in each named phase of a tracker's steps, summed over frames."""

    def __init__(self):
        self.seconds = defaultdict(float)

    @contextmanager
    def __call__(self, phase):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[phase] += time.perf_counter() - t0


class Tracker(abc.ABC):
    """The interface every tracker offers to :func:`run_schedule` and the pipeline.

    ``start`` begins a run at a key frame, ``step`` moves a state to the next
    frame; both return ``(state, FrameResult)``.  ``n`` is the number of
    contours it carries (particles; 1 for a single contour), ``timer`` the
    seconds per phase, ``history`` the stored particles for the smoother
    (None for a tracker without particles), ``close`` frees its workers.
    """

    name: str = "tracker"
    n: int = 1

    def __init__(self, config: Config, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self.timer = PhaseTimer()

    @abc.abstractmethod
    def start(self, index: int, image: np.ndarray, mask: np.ndarray) -> tuple:
        """The state and result at key frame ``index`` from the given outline ``mask``."""

    @abc.abstractmethod
    def step(self, index: int, image: np.ndarray, state) -> tuple:
        """The state and result at frame ``index`` from the previous frame's ``state``."""

    @property
    def history(self) -> ParticleHistory | None:
        return None

    def close(self) -> None:  # noqa: B027 (an optional hook: most trackers hold nothing)
        """Free what the tracker holds (worker threads); a tracker without any does nothing."""


def flow_from_config(config: Config, fixed_means=None) -> Flow:
    """The level-set flow the config describes (region, edge or mixed energy)."""
    e = config.energy
    w_region, w_edge = {"region": (1.0, 0.0), "edge": (0.0, 1.0), "mixed": (1.0 - e.edge_weight, e.edge_weight)}[e.kind]
    return Flow(
        w_region=w_region,
        w_edge=w_edge,
        mu=e.mu,
        potential=e.potential,
        potential_scale=e.potential_scale,
        stats=e.region_stats,
        stats_band=e.stats_band,
        fixed_means=fixed_means,
        edge_sigma=e.edge_sigma,
        edge_lambda=e.edge_lambda,
        balloon=e.balloon,
    )
