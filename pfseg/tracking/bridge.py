"""Between two key frames: tracked from both ends, held to the shape the keys imply, as far as the image earns.

With several key frames (a user who outlines every k-th slice), a frame
between two keys is known from both sides.  Each bridge (the frames strictly
between two neighbouring keys) is

1. tracked forwards from its lower key and backwards from its upper key,
   each run going one step further, onto the other key (its *landing*);
2. given the shape the two keys imply (:func:`pfseg.levelset.interpolation.interpolated_sdfs`:
   the keys morphed into each other along the structure's centroid path, with the area the keys'
   areas imply), its boundary moved by the frame's intensities as far as they earn
   (:mod:`pfseg.levelset.intensity_band`, gain measured on the keys as below);
3. filled with ``phi = (1 - a) phi_shape + a phi_tracks``, ``phi_tracks`` the two tracks
   blended by ``(1 - w) q_forward`` and ``w q_backward``: ``w`` the frame's position between the
   keys (the nearer key's track counts more), ``q`` each run's landing Dice on the other key (a
   run that lost the structure on its way counts little), and ``a`` the *image trust* in
   [0, 1], measured per run on the keys.

The keys are the user's truth in the user's own scan, so they say how far the
image can be trusted there.  Each inner key is predicted without itself, both
ways at once: the shape the keys on either side of it imply, and the tracks
from those keys that landed on it, blended as in 3.  The evidence gain is
the one that moves the predicted shapes' boundaries best onto the keys
(:func:`measure_evidence`, each key's intensities from the other keys); the
trust is then the blend weight that predicts the inner keys best (the lowest
within ``TRUST_GAIN`` of the best), so where the tracks land no better than
the shape alone, the trust is 0 and the bridges are the interpolated shape,
moved by the evidence only as far as that predicted the keys better: never
worse than interpolating, as far as the keys can tell.  A gain of 0 leaves
the shape as interpolated.  These predictions span two
gaps, so they are a harder test than the bridges themselves meet.  With only
two keys there is no inner key; the landings are then scored against the
start outline moved to the landed-on key's centroid (what the shape alone
predicts when it knows where the structure is).  The key outlines are never
moved.

Frames before the first and after the last key are tracked outwards as
without bridges where the tracks predict the keys better than the implied
shape without the evidence (the trust measured on those shapes is above 0:
``tracked_beyond`` in the calibration).  Elsewhere they are empty, with ``ended`` in their ``extra``: the outlines bound the structure
(a user who outlines every few slices outlines its first and last), and the
image, which could not be trusted between them, cannot say where it goes on
beyond them.  On the whole crops of the real structures of
``benchmarks/anatomy.py`` (not cut to the structure's slices as the
benchmarks cut them), with the first and last slice of at least 20 pixels
and every 5th or 10th between as keys, the truth is empty on 1360 of the
1424 frames beyond the outermost keys, and tracked outwards the masks were
not empty on 468 of 680 such frames (keys every 10th slice; measured once
with a script, not by a benchmark of the repository).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from ..levelset import sdf_from_mask
from ..levelset.intensity_band import GainTrial, IntensityRatio, band_samples, best_gain, ratio_of, refined
from ..levelset.interpolation import interpolated_sdfs
from ..metrics import dice
from .frame_result import FrameResult, TrackResult
from .schedule import run_schedule

# the image trusts tried, and how much better a trust must predict the keys than the lowest one near it
TRUST_GRID = np.linspace(0.0, 1.0, 11)
TRUST_GAIN = 0.005
# a run that landed with this Dice or less still counts a little: two runs that both failed are then blended by
# position alone, and the trust (measured on the same blend) says how much that is worth
LANDING_FLOOR = 0.05
# the implied shape's error grows with the square of the distance to the nearest key (a smooth structure's slices
# leave the chord between two keys quadratically), and the image's pull on its boundary with it.  On the 20 real
# cases of benchmarks/interp.py (keys every 5th / 10th / 20th slice), power 0 gave 0.920 / 0.876 / 0.778 with one
# case 0.07 below the shape alone, power 1 0.927 / 0.884 / 0.779 with two cases at 10 and 20 more than 0.02 below
# the best other interpolation, power 2 0.924 / 0.887 / 0.769 and none
GAIN_DISTANCE_POWER = 2.0


def gain_scale(d: float, measured_at: float) -> float:
    """The evidence gain's factor ``d`` slices from the nearest key, for a gain measured ``measured_at`` from it.

    At most 1: beyond the distance it was measured at, the gain is not extrapolated (on the 29 development
    cases of benchmarks/interp.py the worst case's loss against the shape alone at every 20th slice went from
    0.18 to 0.09 with this cap and the gain grid ending at 4, the means within 0.006).
    """
    return min(1.0, (d / measured_at) ** GAIN_DISTANCE_POWER)


@dataclass(frozen=True)
class Prediction:
    """A key outline predicted without itself: by the shape alone, and by the tracks that landed on it."""

    shape: np.ndarray  # (M, N) signed distance
    track: np.ndarray  # (M, N) signed distance
    truth: np.ndarray  # (M, N) bool: the key's outline
    frame: int  # the key predicted
    distance: float  # slices from it to the nearest key the prediction used
    sources: tuple  # the keys whose intensities may be used to predict it


@dataclass(frozen=True)
class Evidence:
    """How far the image moves the implied shape's boundary (:mod:`pfseg.levelset.intensity_band`).

    The gain was measured on predictions ``distance`` slices from their nearest key; a frame ``d``
    slices from its nearest key gets the gain times :func:`gain_scale`.
    """

    gain: float
    distance: float
    ratio: IntensityRatio | None  # from every key; None when the gain is 0
    scores: dict  # {gain: the predictions' mean Dice}

    def shape(self, sdf: np.ndarray, frame: np.ndarray, d: float) -> np.ndarray:
        """The signed distance (M, N) of ``sdf``'s outline moved by the evidence of ``frame``, ``d`` slices from a key."""
        if self.gain <= 0 or self.ratio is None:  # the ratio is measured whenever the gain is above 0
            return sdf
        return sdf_from_mask(refined(sdf, self.ratio(frame), self.gain * gain_scale(d, self.distance)))


@dataclass
class Calibration:
    """The image trust a run measured on its keys, and how well each extreme predicted them."""

    trust: float
    predictions: int
    by: str  # "inner keys" or "landings"
    shape_dice: float  # the mean Dice of the shape alone (trust 0), its boundary moved by the evidence
    track_dice: float  # and of the tracks alone (trust 1)
    evidence: Evidence | None = None
    # the tracks predict the keys better than the implied shape without the image's evidence: the frames beyond
    # the outermost keys are tracked; otherwise the structure ends at them
    beyond: bool = False

    def to_dict(self) -> dict:
        out = {
            "image_trust": round(self.trust, 3),
            "predictions": self.predictions,
            "measured_on": self.by,
            "shape_dice": round(self.shape_dice, 4),
            "track_dice": round(self.track_dice, 4),
            "tracked_beyond": self.beyond,
        }
        if self.evidence is not None:
            out["intensity_gain"] = self.evidence.gain
            out["gain_distance"] = round(self.evidence.distance, 2)
            out["implied_shape_dice"] = round(self.evidence.scores.get(0.0, float("nan")), 4)
        return out


def bridges(keys) -> list:
    """(lower, upper) of every pair of neighbouring keys with a frame between them."""
    order = sorted(keys)
    return [(lo, hi) for lo, hi in zip(order, order[1:]) if hi - lo > 1]


def planned_steps(n_frames: int, keys, bridged: bool = True) -> int:
    """How many times :func:`track_frames` calls ``progress``: a progress bar's total."""
    if not bridged or not bridges(keys) or any(not np.any(m) for m in keys.values()):
        return n_frames
    order = sorted(keys)
    outward = order[0] + (n_frames - 1 - order[-1])
    return outward + 2 * (order[-1] - order[0]) + len(keys)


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


def calibrate(predictions: list, by: str = "inner keys") -> Calibration:
    """The image trust that best predicts the keys (the lowest within ``TRUST_GAIN`` of the best); 0 with none."""
    if not predictions:
        return Calibration(0.0, 0, by, float("nan"), float("nan"))
    scores = np.array(
        [np.mean([dice(((1 - a) * p.shape + a * p.track) < 0, p.truth) for p in predictions]) for a in TRUST_GRID]
    )
    trust = float(TRUST_GRID[np.flatnonzero(scores >= scores.max() - TRUST_GAIN)[0]])
    return Calibration(trust, len(predictions), by, float(scores[0]), float(scores[-1]))


def landings(keys: dict, ahead: dict, behind: dict) -> tuple:
    """Per pair of neighbouring keys, the Dice of its forward run's landing and of its backward run's: two dicts."""
    forward = {(lo, hi): dice(run[hi].mask, keys[hi]) for (lo, hi), run in ahead.items()}
    backward = {(lo, hi): dice(run[lo].mask, keys[lo]) for (lo, hi), run in behind.items()}
    return forward, backward


def run_weights(w: float, q_forward: float, q_backward: float) -> tuple:
    """The forward and backward runs' weights at position ``w``: nearness times landing Dice (at least the floor)."""
    return (1 - w) * max(q_forward, LANDING_FLOOR), w * max(q_backward, LANDING_FLOOR)


def centroid_move(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The (row, column) shift that takes mask ``a``'s centroid to mask ``b``'s."""
    return np.array(ndimage.center_of_mass(b)) - np.array(ndimage.center_of_mass(a))


def blended_tracks(forward: FrameResult, backward: FrameResult, w: float, q_forward: float, q_backward: float):
    """The two tracks' signed distances blended by position (``w`` towards the backward one) and landing quality.

    Each run counts in proportion to how near its key is and how well it landed on the other key: a run
    that loses the structure on its way lands badly and counts little.
    """
    a, b = run_weights(w, q_forward, q_backward)
    f, g = forward.mask, backward.mask
    if not f.any() or not g.any():  # a run that lost the object has no outline to blend: the other decides
        return sdf_from_mask(f if f.any() else g)
    return (a * sdf_from_mask(f) + b * sdf_from_mask(g)) / (a + b)


def inner_predictions(keys: dict, ahead: dict, behind: dict) -> list:
    """Each inner key predicted from its two neighbours: their implied shape and their tracks' landings.

    The two landings are weighed as in the bridges, by each direction's mean landing Dice on the other keys
    (the landings on this key are what is predicted).
    """
    order = sorted(keys)
    forward, backward = landings(keys, ahead, behind)
    out = []
    for p, j, q in zip(order, order[1:], order[2:]):
        shape = interpolated_sdfs({k: m for k, m in keys.items() if k != j}, [j])[j]
        q_f = float(np.mean([d for (lo, hi), d in forward.items() if hi != j] or [1.0]))
        q_b = float(np.mean([d for (lo, hi), d in backward.items() if lo != j] or [1.0]))
        track = blended_tracks(ahead[p, j][j], behind[j, q][j], (j - p) / (q - p), q_f, q_b)
        others = tuple(k for k in order if k != j)
        out.append(Prediction(shape, track, keys[j], j, float(min(j - p, q - j)), others))
    return out


def landing_predictions(keys: dict, ahead: dict, behind: dict) -> list:
    """Each landing against its start outline moved to the landed-on key's centroid."""
    out = []
    for (lo, hi), run in ahead.items():
        for start, end, landed in ((lo, hi, run[hi]), (hi, lo, behind[lo, hi][lo])):
            move = centroid_move(keys[start], keys[end])
            shape = ndimage.shift(sdf_from_mask(keys[start]), move, order=1, mode="nearest")
            out.append(Prediction(shape, sdf_from_mask(landed.mask), keys[end], end, float(abs(end - start)), (start,)))
    return out


def measure_evidence(frames, keys: dict, predictions: list) -> Evidence:
    """The gain (:func:`pfseg.levelset.intensity_band.best_gain`) that best moves the predictions' shapes onto their keys.

    Each prediction's intensities come from its ``sources`` only, never from the key it predicts.
    """
    if not predictions:
        return Evidence(0.0, 1.0, None, {})
    distance = float(np.median([p.distance for p in predictions]))
    samples = {k: band_samples(frames[k], m) for k, m in keys.items()}  # once per key: n keys, not n^2 distances
    trials = []
    for p in predictions:
        ratio = ratio_of([samples[k] for k in p.sources])
        trials.append(GainTrial(p.shape, ratio(frames[p.frame]), p.truth, gain_scale(p.distance, distance)))
    gain, scores = best_gain(trials)
    return Evidence(gain, distance, ratio_of(list(samples.values())) if gain > 0 else None, scores)


def moved_by(evidence: Evidence, frames, predictions: list) -> list:
    """The predictions with their shapes moved by ``evidence`` as a bridged frame's would be."""
    return [replace(p, shape=evidence.shape(p.shape, frames[p.frame], p.distance)) for p in predictions]


def calibrated(frames, keys: dict, ahead: dict, behind: dict) -> Calibration:
    """The run's evidence gain, then its image trust, both measured on its keys predicted without themselves."""
    if len(keys) > 2:
        predictions, by = inner_predictions(keys, ahead, behind), "inner keys"
    else:
        predictions, by = landing_predictions(keys, ahead, behind), "landings"
    evidence = measure_evidence(frames, keys, predictions)
    beyond = calibrate(predictions, by).trust > 0
    return replace(calibrate(moved_by(evidence, frames, predictions), by), evidence=evidence, beyond=beyond)


ENDED = "beyond the outlined slices, where tracking did not predict the outlines better than their shape did"


def _ended(frames, order, progress) -> dict:
    """Empty results for the frames outside the outlined ones: there the structure has ended."""
    shape = np.shape(frames[order[0]])
    out = {}
    for t in [*range(order[0]), *range(order[-1] + 1, len(frames))]:
        source = t + 1 if t < order[0] else t - 1
        empty = np.zeros(shape, bool)
        out[t] = FrameResult(t, empty, 0.0, False, source, extra={"ended": ENDED}, probability=empty.astype(np.uint8))
        if progress is not None:
            progress(1)
    return out


def keys_agree(a: np.ndarray, b: np.ndarray) -> float:
    """The Dice of two key outlines with their centroids aligned: how much the shape changes across a bridge."""
    moved = ndimage.shift(a.astype(float), centroid_move(a, b), order=1, mode="constant") >= 0.5
    return round(dice(moved, b), 4)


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
    if not spans or any(not np.any(m) for m in keys.values()):
        return run_schedule(tracker, frames, keys, progress)
    order, last = sorted(keys), len(frames) - 1
    by_index: dict = {}
    ahead, behind = {}, {}
    for lo, hi in zip(order, order[1:]):  # neighbours with no frame between too: every key gets both landings
        ahead[lo, hi] = _run(tracker, frames, keys, lo, hi, progress)
        behind[lo, hi] = _run(tracker, frames, keys, hi, lo, progress)
    for k in order:  # last, so the history's key frames are starts again (a landing stepped onto each)
        _, by_index[k] = tracker.start(k, frames[k], keys[k])
        if progress is not None:
            progress(1)
    calibration = calibrated(frames, keys, ahead, behind)
    evidence = calibration.evidence
    assert evidence is not None  # calibrated() measures it for every run it calibrates
    if calibration.beyond:  # before the first key and after the last: tracked outwards, as without bridges
        if order[0] > 0:
            by_index.update(_run(tracker, frames, keys, order[0], 0, progress))
        if order[-1] < last:
            by_index.update(_run(tracker, frames, keys, order[-1], last, progress))
    else:
        by_index.update(_ended(frames, order, progress))
    shapes = interpolated_sdfs(keys, [t for lo, hi in spans for t in range(lo + 1, hi)])
    forward, backward = landings(keys, ahead, behind)
    for lo, hi in spans:
        agree, quality = keys_agree(keys[lo], keys[hi]), (forward[lo, hi], backward[lo, hi])
        for t in range(lo + 1, hi):
            by_index[t] = ahead[lo, hi][t]
            shape = evidence.shape(shapes[t], frames[t], min(t - lo, hi - t))
            _fill(by_index[t], behind[lo, hi][t], shape, (t - lo) / (hi - lo), calibration.trust, quality)
            by_index[t].extra.update(bridge=[int(lo), int(hi)], keys_agree=agree, intensity_gain=evidence.gain)
    for k in order:
        by_index[k].extra["calibration"] = calibration.to_dict()
    return TrackResult(frames=[by_index[t] for t in range(len(frames))])


def _fill(forward: FrameResult, backward: FrameResult, shape: np.ndarray, w: float, trust: float, quality) -> None:
    """Make ``forward`` the bridged frame: its mask and probability blended as the module says.

    ``quality`` is the bridge's (forward, backward) landing Dice.  Its ``extra`` also gets
    ``tracks_agree`` (the Dice of the two tracks) and ``shape_vs_tracks`` (of the implied shape and the
    tracks' blend): how far the image and the keys' shape disagree there.
    """
    track = blended_tracks(forward, backward, w, *quality)
    forward.extra.update(
        tracks_agree=round(dice(forward.mask, backward.mask), 4), shape_vs_tracks=round(dice(shape < 0, track < 0), 4)
    )
    lost = not (track < 0).any()  # both runs lost the object: the shape alone, rather than nothing
    forward.mask = shape < 0 if lost else ((1 - trust) * shape + trust * track) < 0
    if forward.probability is not None and backward.probability is not None:
        a, b = run_weights(w, *quality)
        p = (a * forward.probability.astype(float) + b * backward.probability.astype(float)) / (a + b)
        forward.probability = np.round((1 - trust) * 255.0 * (shape < 0) + trust * p).astype(np.uint8)
    forward.extra.update(image_trust=round(trust, 3), landings=[round(quality[0], 4), round(quality[1], 4)])
