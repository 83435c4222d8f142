"""What every tracker shares: the key-frame schedule and the per-frame result."""

from __future__ import annotations

import abc
import threading
import time
from collections import Counter, defaultdict
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import Config
from ..levelset import Flow
from ..smc import ParticleHistory


@dataclass(frozen=True)
class Patch:
    """A frame-sized array kept as the box around its non-zero values: ``values`` at (r0, c0) of ``shape``.

    A track keeps every frame's mask and probability map: on a 512 x 512
    frame 0.5 MB a frame in full, a few tens of kB as the object's box.
    """

    values: np.ndarray
    r0: int
    c0: int
    shape: tuple

    @classmethod
    def of(cls, full) -> Patch:
        full = np.asarray(full)
        rows, cols = np.nonzero(full.any(axis=1))[0], np.nonzero(full.any(axis=0))[0]
        if len(rows) == 0:
            return cls(full[:0, :0].copy(), 0, 0, full.shape)
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        return cls(full[r0:r1, c0:c1].copy(), int(r0), int(c0), full.shape)

    def full(self) -> np.ndarray:
        out = np.zeros(self.shape, dtype=self.values.dtype)
        h, w = self.values.shape
        out[self.r0 : self.r0 + h, self.c0 : self.c0 + w] = self.values
        return out


@dataclass
class FrameResult:
    """One frame's estimate: its mask and the numbers the report shows.

    ``mask`` and ``probability`` read and write full (M, N) arrays; they
    are kept as :class:`Patch` es.
    """

    index: int
    mask: np.ndarray  # (M, N) bool
    energy: float
    is_key: bool
    source: int | None = None  # the frame it was tracked from; set by run_schedule
    seconds: float = 0.0  # time of its step; set by run_schedule
    extra: dict = field(default_factory=dict)
    probability: np.ndarray | None = None  # (M, N) uint8, 0-255: the weighted share of particles covering a pixel

    @property
    def area(self) -> int:
        return int(self._mask.values.sum())  # type: ignore[attr-defined]  # the Patch the mask property keeps


def _patched(name):
    """A property that keeps a full-frame array as a :class:`Patch` in ``_<name>`` (None stays None)."""

    def get(self):
        patch = getattr(self, "_" + name)
        return None if patch is None else patch.full()

    def put(self, value):
        setattr(self, "_" + name, None if value is None else Patch.of(value))

    return property(get, put)


# set after the dataclass is made: its __init__ assigns through them, and its defaults are already bound
FrameResult.mask = _patched("mask")
FrameResult.probability = _patched("probability")


@dataclass
class TrackResult:
    frames: list

    @property
    def masks(self) -> np.ndarray:
        return np.stack([f.mask for f in self.frames])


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
    order: list[tuple[int, int | None]] = []
    bounds = keys[1:] + [n_frames]
    for key, stop in zip(keys, bounds):
        order.append((key, None))
        order.extend((t, t - 1) for t in range(key + 1, stop))
    order.extend((t, t + 1) for t in range(keys[0] - 1, -1, -1))
    return order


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


class ScheduledRun:
    """One tracker's way through the frames: its schedule, the states still needed and the results so far."""

    def __init__(self, tracker, n_frames: int, keys: dict):
        self.tracker, self.keys = tracker, keys
        self.order = schedule(n_frames, keys)
        # how many frames still start from each frame's state; a state is dropped once unused
        self.pending = Counter(source for _, source in self.order if source is not None)
        self.states: dict = {}
        self.results: dict = {}
        self.position = 0

    @property
    def done(self) -> bool:
        return self.position >= len(self.order)

    @property
    def next_step(self) -> tuple:
        """(target, source) of the next step; source None at a key frame."""
        return self.order[self.position]

    def advance(self, image):
        """Track the next target frame, given as ``image``; returns its FrameResult."""
        target, source = self.next_step
        t0 = time.perf_counter()
        if source is None:
            state, result = self.tracker.start(target, image, self.keys[target])
        else:
            state, result = self.tracker.step(target, image, self.states[source])
        result.seconds = time.perf_counter() - t0
        result.source = source
        self.results[target] = result
        if self.pending[target]:
            self.states[target] = state
        if source is not None:
            self.pending[source] -= 1
            if not self.pending[source]:
                del self.states[source]
        self.position += 1
        return result

    def track_result(self, n_frames: int) -> TrackResult:
        return TrackResult(frames=[self.results[t] for t in range(n_frames)])


def run_schedule(tracker, frames, keys: dict, progress=None) -> TrackResult:
    """Drive a tracker over every frame: ``start`` at key frames, ``step`` from the source frame's state.

    ``frames`` is anything with ``len`` whose ``frames[t]`` is frame ``t`` (an array, or
    :class:`~pfseg.io.frames.Frames`, which makes each frame when it is read).
    """
    run = ScheduledRun(tracker, len(frames), keys)
    while not run.done:
        run.advance(frames[run.next_step[0]])
        if progress is not None:
            progress(1)
    return run.track_result(len(frames))


# a run whose warm-up takes longer than this is compiling (a cached one loads in about 0.3 s): say so
COMPILE_NOTICE_S = 1.5
COMPILE_NOTICE = (
    "compiling pfseg's kernels: once after installing, about 20-30 s (`pfseg compile` does it for every method)"
)


def warm_up(tracker_cls, config: Config, notice=None) -> float:
    """Run ``tracker_cls`` on a tiny two-frame sequence; returns the seconds it took.

    The first run of pfseg compiles every numba kernel (later runs load
    them from numba's cache): paying that here, with the argument types of
    the real run, keeps compile time out of the tracking time and lets the
    report show it separately.  Its random draws come from a generator of
    its own, so the user's seeded draws are untouched.  ``notice``
    (callable(str), optional) is called with ``COMPILE_NOTICE`` from a timer
    thread if the warm-up is still running after ``COMPILE_NOTICE_S``: a
    first run would otherwise sit silent for half a minute.
    """
    t0 = time.perf_counter()
    timer = threading.Timer(COMPILE_NOTICE_S, notice, args=(COMPILE_NOTICE,)) if notice is not None else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    try:
        warm_run(tracker_cls, config)
    finally:
        if timer is not None:
            timer.cancel()
    return time.perf_counter() - t0


def warm_frames():
    """The tiny two-frame sequence warm-ups track: frames (2, 40, 40) and the first frame's disk."""
    rr, cc = np.mgrid[:40, :40]
    disk = (rr - 20) ** 2 + (cc - 19) ** 2 < 64
    return np.stack([0.3 + 0.4 * disk, 0.3 + 0.4 * np.roll(disk, 1, axis=1)]), disk


def warm_run(tracker_cls, config: Config):
    """(TrackResult, particle history or None) of ``tracker_cls`` with 2 particles on a tiny two-frame disk."""
    small = replace(config, tracker=replace(config.tracker, n_particles=2, workers=1))
    frames, disk = warm_frames()
    tracker = tracker_cls(small, np.random.default_rng(0))
    try:
        result = run_schedule(tracker, frames, {0: disk})
    finally:
        tracker.close()
    return result, tracker.history
