"""The warm-up: a tiny track that compiles (or loads) the numba kernels before a real run, timed apart."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np

from ..config import Config
from ..parallel_compile import mark_warm, precompile, warm_up_key
from .schedule import run_schedule

# a run whose warm-up takes longer than this is compiling (a cached one loads in about 0.3 s): say so
COMPILE_NOTICE_S = 1.5
COMPILE_NOTICE = (
    "compiling pfseg's kernels: once after installing, about 10-25 s (`pfseg compile` does it for every method)"
)


def warm_up(tracker_cls, config: Config, notice=None, parallel: bool = True, also: tuple = ()) -> float:
    """Run ``tracker_cls`` on a tiny two-frame sequence; returns the seconds it took.

    The first run of pfseg compiles every numba kernel (later runs load
    them from numba's cache): paying that here, with the argument types of
    the real run, keeps compile time out of the tracking time and lets the
    report show it separately.  Its random draws come from a generator of
    its own, so the user's seeded draws are untouched.

    Parameters
    ----------
    tracker_cls : type
        A tracker of :data:`pfseg.tracking.TRACKERS`.
    config : Config
    notice : callable(str), optional
        Called with ``COMPILE_NOTICE`` from a timer thread if the warm-up
        is still running after ``COMPILE_NOTICE_S``: a first run would
        otherwise sit silent for seconds.
    parallel : bool
        On a cache this warm-up has not run on, first compile its kernels
        in several processes at once (:func:`pfseg.parallel_compile.precompile`),
        at most ``config.tracker.workers`` when that is set (a batch case's
        share of the cores).
    also : tuple of str
        Other warm-ups whose kernels to compile with this one's on a first
        run (the smoother's, before ``pfseg run`` smooths): they are not run
        here, only compiled, and load from the cache when their stage runs.
    """
    t0 = time.perf_counter()
    timer = threading.Timer(COMPILE_NOTICE_S, notice, args=(COMPILE_NOTICE,)) if notice is not None else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    keys = [warm_up_key(tracker_cls.name, config.levelset.scheme)]
    try:
        if parallel:
            precompile(keys + list(also), processes=config.tracker.workers or None)
        warm_run(tracker_cls, config)
        mark_warm(keys)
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
