"""Several objects in one run, in memory: tracked jointly, smoothed one by one, kept disjoint.

An ``--init`` whose mask or label volume holds several non-zero values
outlines one object per value (:func:`pfseg.init.initial_objects`).  Each
object has its own tracker, random generator (seeded with the run's seed, so
an object meets the draws it would meet alone and differs from its
single-object track only by the coupling), key frames and particle history;
:func:`pfseg.tracking.joint.run_joint` steps them side by side.  What comes
out is a :class:`LabelledTrack`: a :class:`~pfseg.stages.Tracked` per object,
whose masks no two share a pixel of.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .config import Config
from .labels import Label, label_dtype, label_set
from .metrics import dice
from .stages import Smoothed, Tracked, frame_progress, smooth_tracked
from .tracking import TRACKERS, assess, planned_steps, track_frames
from .tracking.bridge import bridges
from .tracking.joint import run_joint


@dataclass
class LabelledTrack:
    """The track of several objects: their labels and a Tracked of each (masks disjoint)."""

    labels: list[Label]
    tracks: list[Tracked]
    timings: dict = field(default_factory=dict)
    labels_file: str | None = None  # the --labels file the names came from

    @property
    def sequence(self):
        return self.tracks[0].sequence

    @property
    def config(self) -> Config:
        return self.tracks[0].config

    @property
    def seed(self) -> int:
        return self.tracks[0].seed

    @property
    def method(self) -> str:
        return self.tracks[0].method

    @property
    def init(self) -> dict:
        """The ``--init`` spec and point, and every object's key frames."""
        first = self.tracks[0].init
        keys = {lab.name: t.init["key_frames"] for lab, t in zip(self.labels, self.tracks)}
        described = {"spec": first["spec"], "point": first["point"], "key_frames": union_keys(keys), "labels": keys}
        return {**described, "labels_file": self.labels_file}

    @cached_property
    def label_masks(self) -> np.ndarray:
        """(T, M, N) uint8 or uint16: each object's label value where it is, 0 elsewhere."""
        return label_masks(self.labels, [t.masks for t in self.tracks])


def union_keys(keys: dict) -> list:
    """Every frame that is a key frame of some object, sorted."""
    return sorted({int(k) for ks in keys.values() for k in ks})


def label_masks(labels, masks) -> np.ndarray:
    """One (T, M, N) label array from each object's (T, M, N) bool masks (disjoint)."""
    out = np.zeros(np.shape(masks[0]), dtype=label_dtype([lab.value for lab in labels]))
    for lab, m in zip(labels, masks):
        out[np.asarray(m, bool)] = lab.value
    return out


def track_objects(sequence, objects: dict, config: Config, seed: int, described: dict, timings: dict,
                  progress_factory=None, names=None) -> LabelledTrack:  # fmt: skip
    """Track every object of ``objects`` ({label value: {key frame: mask}}) jointly; a LabelledTrack.

    ``described`` holds the ``--init`` spec and point; ``timings`` the read,
    init and compile times so far; ``names`` the ``--labels`` file's
    ``{value: (name, colour or None)}``.
    """
    import contextlib

    labels = label_set(objects, names)
    keys = [objects[lab.value] for lab in labels]
    tracker_cls = TRACKERS[config.tracker.method]
    trackers = [tracker_cls(config, np.random.default_rng(seed)) for _ in labels]
    factory = progress_factory or (lambda total: contextlib.nullcontext(None))
    t1 = time.perf_counter()
    bridged = config.tracker.bridging == "both_ends" and any(bridges(k) for k in keys)
    try:
        if bridged:
            results = _bridged(trackers, sequence.frames, keys, factory)
        else:
            with factory(len(sequence) * len(labels)) as bar:
                results = run_joint(
                    trackers, sequence.frames, keys, config.init.coupling, config.energy.stats_band, frame_progress(bar)
                )
    finally:
        for tr in trackers:
            tr.close()
    timings["track"] = time.perf_counter() - t1
    tracks = []
    for lab, tr, res, k in zip(labels, trackers, results, keys):
        assess(res.frames, tr.n)
        phases = {"track_phases": {p: round(v, 4) for p, v in tr.timer.seconds.items()}} if tr.timer.seconds else {}
        init = {**described, "label": lab.value, "key_frames": sorted(int(t) for t in k)}
        tracks.append(Tracked(sequence, config, seed, init, k, res.frames, tr.history, tr.name, phases))
    return LabelledTrack(labels, tracks, timings)


def _bridged(trackers, frames, keys, factory) -> list:
    """Each object tracked on its own with its bridges (:func:`~pfseg.tracking.track_frames`), then kept disjoint.

    A bridge is held to the shape its object's keys imply, so the objects are
    not stepped side by side here: a pixel two of them claim goes to the more
    probable (:func:`disjoint`), a key frame's outline first.
    """
    total = sum(planned_steps(len(frames), k) for k in keys)
    with factory(total) as bar:
        results = [track_frames(tr, frames, k, frame_progress(bar)) for tr, k in zip(trackers, keys)]
    probabilities = [np.stack([_probability(f) for f in r.frames]) for r in results]
    masks = disjoint([r.masks for r in results], probabilities, keys)
    for r, m in zip(results, masks):
        for f in r.frames:
            f.mask = m[f.index]
    return results


def _probability(frame) -> np.ndarray:
    """A frame's probability map (0-255), or its mask as one where the tracker keeps none."""
    p = frame.probability
    return (frame.mask * 255).astype(np.uint8) if p is None else p


def smooth_objects(histories, tracked_masks, key_frames, smoother, kept=None) -> list[Smoothed]:
    """Smooth each object's track (:func:`~pfseg.stages.smooth_tracked`), then keep the smoothed masks disjoint.

    ``kept`` (one iterable per object, optional): frames whose tracked masks stay (the bridges).

    A pixel two smoothed objects claim goes to the one whose smoothed
    probability is higher (a tie to the object listed first); each object's
    per-frame numbers are then measured again.
    """
    kept = kept or [()] * len(histories)
    smoothed = [
        smooth_tracked(h, m, k, smoother, kept=b) for h, m, k, b in zip(histories, tracked_masks, key_frames, kept)
    ]
    masks = disjoint([s.masks for s in smoothed], [s.probability for s in smoothed], key_frames)
    for s, m, tracked in zip(smoothed, masks, tracked_masks):
        s.masks = m
        for f in s.frames:
            t = f["index"]
            f["area_px"] = int(m[t].sum())
            f["dice_tracked_vs_smoothed"] = round(float(dice(np.asarray(tracked[t], bool), m[t])), 6)
    return smoothed


# above any probability (0-255): an outline drawn on a key frame is never cut
KEY_PRIORITY = 256


def disjoint(masks, probabilities, key_frames=None) -> list:
    """Each object's (T, M, N) masks with every pixel two claim given to the more probable (first on a tie).

    ``key_frames`` (one iterable per object): on those frames the object's outline wins every pixel.
    """
    masks = [np.asarray(m, bool).copy() for m in masks]
    best = np.full(masks[0].shape, -1, dtype=np.int16)
    owner = np.full(masks[0].shape, -1, dtype=np.int16)
    for j, (m, p) in enumerate(zip(masks, probabilities)):
        p = (m * 255).astype(np.int16) if p is None else np.asarray(p, np.int16).copy()
        for k in key_frames[j] if key_frames is not None else ():
            p[int(k)][m[int(k)]] = KEY_PRIORITY
        wins = m & (p > best)
        owner[wins], best[wins] = j, p[wins]
    for j, m in enumerate(masks):
        m &= owner == j
    return masks
