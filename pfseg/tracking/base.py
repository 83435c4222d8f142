"""What every tracker shares: the key-frame schedule and the per-frame result."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..config import Config
from ..levelset import Flow


@dataclass
class FrameResult:
    """One frame's estimate: its mask and the numbers the report shows."""

    index: int
    mask: np.ndarray
    energy: float
    is_key: bool
    source: int | None
    seconds: float
    extra: dict = field(default_factory=dict)

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass
class TrackResult:
    frames: list

    @property
    def masks(self) -> np.ndarray:
        return np.stack([f.mask for f in self.frames])


def schedule(n_frames: int, keys) -> list:
    """Order of work as (target, source) pairs; a key frame has source None.

    Each key frame starts a forward run that stops before the next key
    frame; frames before the first key frame are tracked backwards from it.
    So with one key frame in the middle the sequence is tracked both ways
    from it, and every frame follows its nearest earlier key frame.
    """
    keys = sorted(keys)
    if not keys:
        raise ValueError("need at least one key frame")
    if keys[0] < 0 or keys[-1] >= n_frames:
        raise ValueError(f"key frames must lie in [0, {n_frames}), got {keys}")
    order = []
    bounds = keys[1:] + [n_frames]
    for key, stop in zip(keys, bounds):
        order.append((key, None))
        order.extend((t, t - 1) for t in range(key + 1, stop))
    order.extend((t, t + 1) for t in range(keys[0] - 1, -1, -1))
    return order


def flow_from_config(config: Config, fixed_means=None) -> Flow:
    """The level-set flow the config describes (region, edge or mixed energy)."""
    e = config.energy
    w_region, w_edge = {"region": (1.0, 0.0), "edge": (0.0, 1.0),
                        "mixed": (1.0 - e.edge_weight, e.edge_weight)}[e.kind]
    return Flow(w_region=w_region, w_edge=w_edge, mu=e.mu, potential=e.potential,
                potential_scale=e.potential_scale, stats=e.region_stats, stats_band=e.stats_band,
                fixed_means=fixed_means, edge_sigma=e.edge_sigma, edge_lambda=e.edge_lambda,
                balloon=e.balloon)


def run_schedule(tracker, frames: np.ndarray, keys: dict, progress=None) -> TrackResult:
    """Drive a tracker over every frame: ``start`` at key frames, ``step`` from the source frame's state."""
    states = {}
    results = {}
    for target, source in schedule(len(frames), keys):
        t0 = time.perf_counter()
        if source is None:
            state, result = tracker.start(target, frames[target], keys[target])
        else:
            state, result = tracker.step(target, frames[target], states[source])
        result.seconds = time.perf_counter() - t0
        result.source = source
        states[target] = state
        results[target] = result
        # a state is needed only by its neighbour in the run; drop the rest to bound memory
        for old in [k for k in states if abs(k - target) > 1]:
            del states[old]
        if progress is not None:
            progress(1)
    return TrackResult(frames=[results[t] for t in range(len(frames))])
