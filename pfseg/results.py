"""What each stage hands the next, in memory: an object's track, the run's track of objects, a smooth.

A run tracks a list of objects; one object is the case of one label.
:func:`pfseg.stages.track_sequence` returns a :class:`Track` (a
:class:`Tracked` per object, masks disjoint), the smooth stage a
:class:`Smoothed` per object, the sysid stage an :class:`Identified` per
object, and the writers of
:mod:`pfseg.stage_outputs` lay either out as one folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .config import Config, SmootherConfig
from .io.common import Sequence
from .labels import ONE_OBJECT, Label, label_dtype
from .smc import ParticleHistory
from .tracking.frame_result import FrameResult

# a smoothed frame whose Dice with the tracked one is below this counts as changed by the smoother
CHANGED_DICE = 0.95


@dataclass
class Tracked:
    """One object's track.

    ``keys`` maps each key frame to its given outline; ``frames`` holds the
    per-frame results (masks, probabilities, report numbers); ``history``
    the particles for the smoother (None for the single tracker).
    """

    sequence: Sequence
    config: Config
    seed: int
    init: dict  # the --init spec, the point and the key frames, as the report shows them
    keys: dict
    frames: list[FrameResult]
    history: ParticleHistory | None
    method: str
    timings: dict = field(default_factory=dict)
    label: Label = ONE_OBJECT

    @cached_property
    def masks(self) -> np.ndarray:
        """(T, M, N) bool: stacked once (the writers, the report, smooth and sysid all read it)."""
        return np.stack([f.mask for f in self.frames])

    @property
    def key_frames(self) -> list[int]:
        return sorted(int(k) for k in self.keys)

    @property
    def bridged(self) -> list[int]:
        """The frames filled between two key frames, and those beyond the outlines where the object ended.

        The smoother keeps their masks (its one-way runs would undo a bridge, and have no particles beyond).
        """
        return [f.index for f in self.frames if "bridge" in f.extra or "ended" in f.extra]

    @property
    def ended(self) -> list[int]:
        """The frames beyond the outlines where the object has ended (empty on purpose, not lost)."""
        return [f.index for f in self.frames if "ended" in f.extra]

    @property
    def probability(self):
        """Each frame's probability map, made when read (a list of them all would be a frame-sized array each)."""
        return (f.probability for f in self.frames) if self.config.output.probability else None


@dataclass
class Track:
    """The run's track: a :class:`Tracked` per object (one for a single region), masks disjoint.

    ``timings`` are the run's (init, compile, track); ``labels_file`` the
    ``--labels`` file the objects' names came from.
    """

    objects: list[Tracked]
    timings: dict = field(default_factory=dict)
    labels_file: str | None = None

    @property
    def labels(self) -> list[Label]:
        return [t.label for t in self.objects]

    @property
    def sequence(self) -> Sequence:
        return self.objects[0].sequence

    @property
    def config(self) -> Config:
        return self.objects[0].config

    @property
    def seed(self) -> int:
        return self.objects[0].seed

    @property
    def method(self) -> str:
        return self.objects[0].method

    @property
    def init(self) -> dict:
        """The ``--init`` spec and point and the key frames: one object's, or every object's and their union."""
        if len(self.objects) == 1:
            return self.objects[0].init
        first = self.objects[0].init
        keys = {t.label.name: t.key_frames for t in self.objects}
        described = {"spec": first["spec"], "point": first["point"], "key_frames": union_keys(keys), "labels": keys}
        return {**described, "labels_file": self.labels_file}

    @cached_property
    def label_masks(self) -> np.ndarray:
        """(T, M, N) uint8 or uint16: each object's label value where it is, 0 elsewhere."""
        return label_masks(self.labels, [t.masks for t in self.objects])


@dataclass
class Smoothed:
    """What the smooth stage made of one object's track: masks (T, M, N), probabilities, per-frame numbers."""

    masks: np.ndarray
    probability: np.ndarray
    frames: list[dict]
    smoother: SmootherConfig
    timings: dict = field(default_factory=dict)
    moves: dict | None = None  # sweeps, proposals and acceptance of the moves; None when there were none
    kept: list = field(default_factory=list)  # frames whose tracked masks were kept (bridges, ended frames)

    @property
    def mean_dice(self) -> float:
        """Mean Dice between the tracked and the smoothed masks."""
        return float(np.mean([f["dice_tracked_vs_smoothed"] for f in self.frames]))

    @property
    def changed(self) -> list[int]:
        """Frames the smoother changed: Dice with the tracked mask below ``CHANGED_DICE``."""
        return [f["index"] for f in self.frames if f["dice_tracked_vs_smoothed"] < CHANGED_DICE]


@dataclass
class Identified:
    """What the sysid stage found of one object: its label and its sysid report (K, spectrum, AR, changes)."""

    label: Label
    report: dict


def union_keys(keys: dict) -> list:
    """Every frame that is a key frame of some object, sorted."""
    return sorted({int(k) for ks in keys.values() for k in ks})


def label_masks(labels, masks) -> np.ndarray:
    """One (T, M, N) label array from each object's (T, M, N) bool masks (disjoint)."""
    out = np.zeros(np.shape(masks[0]), dtype=label_dtype([lab.value for lab in labels]))
    for lab, m in zip(labels, masks):
        out[np.asarray(m, bool)] = lab.value
    return out
