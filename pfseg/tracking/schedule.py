"""The key-frame schedule: which frame each step tracks from which, and one tracker run along it."""

from __future__ import annotations

import time
from collections import Counter

from .frame_result import TrackResult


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
