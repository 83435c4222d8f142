"""Per-frame confidence and the ``suspect`` flag: where a track likely drifted.

Five signs, each scored in [0, 1]; the confidence is the smallest:

- fit: the region energy per unit contour length, relative to the key frame
  of the frame's run (1 = as good a fit as the outlined frame). Score 1 up
  to 1x, 0.5 at 2x, 0 at 3x; suspect above 2x ("low likelihood"), where
  the tracker measures ``shape_from_key`` only when that is above 0.2 too:
  a bad fit of an estimate that keeps the key's shape is the frame's doing
  (an outlier frame, a noise burst), not a track gone wrong.
- ESS: the effective sample size as a fraction of the particles. Score 1 from
  10 % up, falling linearly to 0. Not a reason to flag a frame: on the
  development seeds 2 of 48 frames it flagged (below 5 %) were poor. A
  one-hypothesis tracker scores 1.
- area change: the relative change of area from the frame it was tracked
  from. Score 1 up to 20 %, 0 at 60 %; suspect above 40 % ("sudden area
  change").
- area from the key: the relative difference of area from the key frame of
  its run. Score 1 up to 30 %, 0 at 70 %; suspect above 50 % ("area far from
  the key frame's"): a leak or a loss that came on slowly. Where the tracker
  measures the shape against the key shape at the estimate's own affine
  pose (``shape_from_key``, the symmetric difference over the area), this
  sign counts only when that is above 0.2: an object that really grew,
  shrank or turned keeps its shape, a glued neighbour or a lost part does
  not (on the development seeds it took the flag's precision on synthetic
  sequences from 0.34 to 0.41 at recall 0.78 -> 0.76).
- evidence: the weight the image energy got at the key frame
  (``energy.evidence``); suspect below 0.5 ("weak evidence: the contour
  follows the prior").

A frame filled between two key frames (a bridge, :mod:`pfseg.tracking.bridge`) is
judged by what bridges go wrong on instead: its confidence is the geometric
mean of ``keys_agree`` (the Dice of the two keys with their centroids
aligned: how much the shape changes across the bridge) and
``shape_vs_tracks`` (the Dice of the shape the keys imply and of the tracks'
blend: whether the image agrees with it), and it is suspect when the keys
differ (``keys_agree`` < 0.7) and the image disagrees (``shape_vs_tracks`` <
0.85): "the keys on either side differ and the image disagrees with the
shape between them".  Measured on the filled slices of
``benchmarks/interp.py`` (every real structure, outlines every 3rd to 20th
slice; those cases have no held-out split and these two thresholds were
chosen on them): recall 0.81 and precision 0.56 for slices below Dice 0.8
over every spacing (0.63-0.85 and 0.43-0.64 by spacing, ``make
bench-interp``), where the tracker's signs flagged almost every slice
(recall 0.97, precision 0.05-0.65 by spacing).

Under ``tracker.frame_modes`` (:mod:`pfseg.tracking.jump`), a frame whose
``absent`` share is above one half is empty as meant: its confidence is
that share, and it is suspect ("the object may be absent from this frame")
below 0.9; a frame whose ``outlier`` share is above one half is suspect
("outlier frame"), and one minus that share is a sixth sign.

An empty mask has confidence 0 ("region lost").  The thresholds were chosen
on the development seeds of ``benchmarks/robust.py`` and its real structures
(recall and precision of the flag for frames with Dice < 0.8, synthetic
frames counted twice as in the held-out set's 20 seeds per kind): the shape
condition on the fit and no ESS reason took them from 0.87 / 0.43 to
0.85 / 0.55.  The held-out figures are in docs/benchmarks.md.
"""

from __future__ import annotations

import numpy as np

from .jump import ABSENT_SHARE


def run_keys(results) -> dict:
    """The key frame each frame's run started from."""
    by_index = {r.index: r for r in results}
    keys = {}
    for r in results:
        k = r
        while k.source is not None:
            k = by_index[k.source]
        keys[r.index] = k.index
    return keys


FIT_SUSPECT, FIT_ZERO = 2.0, 3.0
ESS_FULL = 0.1
STEP_FULL, STEP_SUSPECT, STEP_ZERO = 0.2, 0.4, 0.6
KEY_FULL, KEY_SUSPECT, KEY_ZERO = 0.3, 0.5, 0.7
SHAPE_SUSPECT = 0.2
WEAK_EVIDENCE = 0.5
BRIDGE_KEYS_DIFFER, BRIDGE_DISAGREE = 0.7, 0.85
# tracker.frame_modes: a frame whose outlier share is above this is flagged; an absent frame is flagged
# unless its absent share is at least SURE_ABSENT
OUTLIER_SHARE = 0.5
SURE_ABSENT = 0.9
BRIDGE_REASON = "the keys on either side differ and the image disagrees with the shape between them"


def _falling(x, full, zero):
    """1 up to ``full``, 0 from ``zero``, linear between."""
    return float(np.clip((zero - x) / (zero - full), 0.0, 1.0))


def assess(results, n_particles: int):
    """Add ``confidence``, ``suspect`` and ``suspect_reasons`` to every result's ``extra``."""
    by_index = {r.index: r for r in results}
    keys = run_keys(results)
    for r in results:
        if r.is_key:
            r.extra.update(confidence=1.0, suspect=False, suspect_reasons=[])
            continue
        if "bridge" in r.extra:
            _assess_bridged(r)
            continue
        if "ended" in r.extra:  # beyond the outlines, where the structure has ended: empty, as meant
            r.extra.update(confidence=1.0, suspect=False, suspect_reasons=[])
            continue
        if _assess_absent(r):
            continue
        key = by_index[keys[r.index]]
        reasons, scores = [], []
        # a fit or a size unlike the key frame's counts where the shape is unlike the key's too
        off_shape = r.extra.get("shape_from_key", float("inf")) > SHAPE_SUSPECT
        fit = r.extra.get("region_per_length", 0.0) / max(key.extra.get("region_per_length", 0.0), 1e-6)
        scores.append(_falling(fit, 1.0, FIT_ZERO))
        if fit > FIT_SUSPECT and off_shape:
            reasons.append("low likelihood")
        if n_particles > 1:
            ess_frac = r.extra.get("ess", float(n_particles)) / n_particles
            scores.append(float(np.clip(ess_frac / ESS_FULL, 0.0, 1.0)))
        change = abs(r.area - by_index[r.source].area) / max(by_index[r.source].area, 1)
        scores.append(_falling(change, STEP_FULL, STEP_ZERO))
        if change > STEP_SUSPECT:
            reasons.append("sudden area change")
        from_key = abs(r.area - key.area) / max(key.area, 1)
        # a change of size that keeps the key's shape is the object's own (scale, viewpoint, shrinking away)
        if off_shape:
            scores.append(_falling(from_key, KEY_FULL, KEY_ZERO))
            if from_key > KEY_SUSPECT:
                reasons.append("area far from the key frame's")
        evidence = r.extra.get("evidence_weight", 1.0)
        scores.append(float(evidence))
        if evidence < WEAK_EVIDENCE:
            reasons.append("weak evidence: the contour follows the prior")
        outlier = r.extra.get("frame_modes", {}).get("outlier", 0.0)
        scores.append(1.0 - outlier)
        if outlier > OUTLIER_SHARE:
            reasons.append("outlier frame: no contour explains it, the contour is the dynamics'")
        confidence = min(scores)
        if r.area == 0:
            confidence = 0.0
            reasons.append("region lost")
        r.extra.update(
            confidence=round(confidence, 3),
            fit=round(fit, 3),
            area_change=round(change, 3),
            area_from_key=round(from_key, 3),
            suspect=bool(reasons),
            suspect_reasons=reasons,
        )


def _assess_absent(r) -> bool:
    """A frame the frame modes judged to show no object: its confidence is that share; whether it was one."""
    absent = r.extra.get("frame_modes", {}).get("absent", 0.0)
    if absent <= ABSENT_SHARE:
        return False
    reasons = [] if absent >= SURE_ABSENT else ["the object may be absent from this frame"]
    r.extra.update(confidence=round(absent, 3), suspect=bool(reasons), suspect_reasons=reasons)
    return True


def _assess_bridged(r) -> None:
    """Confidence and suspect flag of a frame filled between two keys (the module's docstring says why)."""
    keys, image = r.extra.get("keys_agree", 1.0), r.extra.get("shape_vs_tracks", 1.0)
    reasons = [BRIDGE_REASON] if keys < BRIDGE_KEYS_DIFFER and image < BRIDGE_DISAGREE else []
    confidence = float(np.sqrt(max(keys, 0.0) * max(image, 0.0)))
    if r.area == 0:
        confidence = 0.0
        reasons.append("region lost")
    r.extra.update(confidence=round(confidence, 3), suspect=bool(reasons), suspect_reasons=reasons)
