"""Between two key frames: tracked from both ends, held to the shape the keys imply, as far as the image earns.

With several key frames (a user who outlines every k-th slice), a frame
between two keys is known from both sides.  Each bridge (the frames strictly
between two neighbouring keys) is

1. tracked forwards from its lower key and backwards from its upper key,
   each run going one step further, onto the other key (its *landing*);
2. given the shape the two keys imply (:func:`pfseg.levelset.interpolation.interpolated_sdfs`:
   the keys' signed distances blended along the centroid path);
3. filled with ``phi = (1 - a) phi_shape + a ((1 - w) phi_forward + w phi_backward)``,
   ``w`` the frame's position between the keys (the nearer key's track counts more) and
   ``a`` the *image trust* in [0, 1], measured per run from the landings.

The keys are the user's truth in the user's own scan, so they say how far the
image can be trusted there: each landing is a prediction of a key outline
from ``k`` frames away, and the trust is the blend weight that predicts the
landed-on keys best when the track is blended with the outline it started
from (the only shape a one-sided prediction has).  Where the track lands no
better than copying its start, the trust is 0 and the bridge is the
interpolated shape: never worse than interpolating.  The key outlines are
never moved.  Frames before the first and after the last key are tracked
outwards as without bridges.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..levelset import sdf_from_mask
from ..levelset.interpolation import interpolated_sdfs
from ..metrics import dice
from .base import FrameResult, TrackResult, run_schedule

# the image trusts tried, and how much better a trust must predict the landings than the next lower one
TRUST_GRID = np.linspace(0.0, 1.0, 11)
TRUST_GAIN = 0.005


@dataclass(frozen=True)
class Landing:
    """One run's arrival on the key it ran towards: the outline it started from, where it landed, the key's."""

    start: np.ndarray  # (M, N) bool
    landed: np.ndarray  # (M, N) bool
    truth: np.ndarray  # (M, N) bool


@dataclass
class Calibration:
    """The image trust a run measured from its landings, and the landings' Dice with and without the image."""

    trust: float
    landings: int
    landing_dice: float  # the tracks' own landings against the keys
    copy_dice: float  # the start outlines against the keys: what the shape alone predicts from one side

    def to_dict(self) -> dict:
        return {
            "image_trust": round(self.trust, 3),
            "landings": self.landings,
            "landing_dice": round(self.landing_dice, 4),
            "start_outline_dice": round(self.copy_dice, 4),
        }


def bridges(keys) -> list:
    """(lower, upper) of every pair of neighbouring keys with a frame between them."""
    order = sorted(keys)
    return [(lo, hi) for lo, hi in zip(order, order[1:]) if hi - lo > 1]


def planned_steps(n_frames: int, keys, bridged: bool = True) -> int:
    """How many times :func:`track_frames` calls ``progress``: a progress bar's total."""
    spans = bridges(keys) if bridged else []
    if not spans:
        return n_frames
    order = sorted(keys)
    outward = order[0] + (n_frames - 1 - order[-1])
    return outward + 2 * sum(hi - lo for lo, hi in spans) + len(keys)


def _run(tracker, frames, keys, origin: int, stop: int, progress) -> dict:
    """Track from key ``origin`` to frame ``stop`` (either way, ``stop`` included): {frame: FrameResult}."""
    step = 1 if stop > origin else -1
    state, _ = tracker.start(origin, frames[origin], keys[origin])
    out = {}
    for t in range(origin + step, stop + step, step):
        t0 = time.perf_counter()
        state, result = tracker.step(t, frames[t], state)
        result.seconds, result.source = time.perf_counter() - t0, t - step
        out[t] = result
        if progress is not None:
            progress(1)
    return out


def calibrate(landings: list) -> Calibration:
    """The image trust that best predicts the landed-on keys (the lowest within ``TRUST_GAIN`` of the best)."""
    if not landings:
        return Calibration(0.0, 0, float("nan"), float("nan"))
    pairs = [(sdf_from_mask(x.start), sdf_from_mask(x.landed), x.truth) for x in landings]
    scores = np.array([np.mean([dice(((1 - a) * s + a * f) < 0, t) for s, f, t in pairs]) for a in TRUST_GRID])
    trust = float(TRUST_GRID[np.flatnonzero(scores >= scores.max() - TRUST_GAIN)[0]])
    return Calibration(trust, len(landings), float(scores[-1]), float(scores[0]))


def track_frames(tracker, frames, keys: dict, progress=None, bridged: bool = True) -> TrackResult:
    """Track every frame from the key outlines, each bridge between two keys from both its ends.

    Parameters
    ----------
    tracker : Tracker
    frames : sequence of (M, N) ndarray
        Anything with ``len`` whose ``frames[t]`` is frame ``t``.
    keys : dict of int -> (M, N) bool ndarray
    progress : callable(int), optional
        Called after every tracker call (:func:`planned_steps` of them).
    bridged : bool
        False tracks every frame from its nearest earlier key only (:func:`run_schedule`).

    Returns
    -------
    TrackResult
        A bridged frame's ``extra`` holds ``bridge`` (its two keys) and ``image_trust``; every
        key frame's holds the run's ``calibration``.
    """
    spans = bridges(keys) if bridged else []
    if not spans:
        return run_schedule(tracker, frames, keys, progress)
    order, last = sorted(keys), len(frames) - 1
    by_index, backward, landings = {}, {}, []
    if order[0] > 0:  # before the first key and after the last: tracked outwards, as without bridges
        by_index.update(_run(tracker, frames, keys, order[0], 0, progress))
    if order[-1] < last:
        by_index.update(_run(tracker, frames, keys, order[-1], last, progress))
    for lo, hi in spans:
        ahead = _run(tracker, frames, keys, lo, hi, progress)
        behind = _run(tracker, frames, keys, hi, lo, progress)
        landings += [Landing(keys[lo], ahead[hi].mask, keys[hi]), Landing(keys[hi], behind[lo].mask, keys[lo])]
        by_index.update({t: r for t, r in ahead.items() if lo < t < hi})
        backward.update({t: r for t, r in behind.items() if lo < t < hi})
    for k in order:  # last, so the history's key frames are starts again (a landing stepped onto each)
        _, by_index[k] = tracker.start(k, frames[k], keys[k])
        if progress is not None:
            progress(1)
    calibration = calibrate(landings)
    shapes = interpolated_sdfs(keys, [t for lo, hi in spans for t in range(lo + 1, hi)])
    for lo, hi in spans:
        for t in range(lo + 1, hi):
            _fill(by_index[t], backward[t], shapes[t], (t - lo) / (hi - lo), calibration.trust, (lo, hi))
    for k in order:
        by_index[k].extra["calibration"] = calibration.to_dict()
    return TrackResult(frames=[by_index[t] for t in range(len(frames))])


def _fill(forward: FrameResult, backward: FrameResult, shape: np.ndarray, w: float, trust: float, ends) -> None:
    """Make ``forward`` the bridged frame: its mask and probability blended as the module says."""
    track = (1 - w) * sdf_from_mask(forward.mask) + w * sdf_from_mask(backward.mask)
    forward.mask = ((1 - trust) * shape + trust * track) < 0
    if forward.probability is not None and backward.probability is not None:
        p = (1 - w) * forward.probability.astype(float) + w * backward.probability.astype(float)
        forward.probability = np.round((1 - trust) * 255.0 * (shape < 0) + trust * p).astype(np.uint8)
    forward.extra.update(bridge=[int(ends[0]), int(ends[1])], image_trust=round(trust, 3))
