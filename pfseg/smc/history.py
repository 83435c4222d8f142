"""The particle history: what the smoother needs of every frame, without dense SDFs."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class FrameParticles:
    """One frame's particles.

    ``points`` (P_total, 2) float32 holds every particle's contour points
    concatenated, ``offsets`` (N + 1,) where each particle's points start,
    ``parts`` (P_total,) int16 which component (polygon) of its particle a
    point belongs to.  ``states`` (N, d) are the effective-basis states,
    ``log_weights`` (N,) the weights after reweighting, ``ancestors`` (N,)
    the index in the previous frame of the frame's run each particle was
    propagated from (-1 at a key frame).
    """

    index: int
    source: int | None
    points: np.ndarray
    offsets: np.ndarray
    parts: np.ndarray
    states: np.ndarray
    log_weights: np.ndarray
    ancestors: np.ndarray

    @classmethod
    def of(cls, index, source, polygons, states, log_weights, ancestors) -> FrameParticles:
        """A frame's particles from each particle's list of polygons (P, 2) and its state, log-weight, ancestor."""
        pts, off, parts = pack_polygons(polygons)
        return cls(
            index=index,
            source=source,
            points=pts,
            offsets=off,
            parts=parts,
            states=np.asarray(states).astype(np.float32),
            log_weights=np.array(log_weights, dtype=float),
            ancestors=np.asarray(ancestors).astype(np.int32),
        )

    def polygons(self, i):
        """The polygons of particle i, each (P, 2)."""
        pts = self.points[self.offsets[i] : self.offsets[i + 1]]
        parts = self.parts[self.offsets[i] : self.offsets[i + 1]]
        return [pts[parts == k].astype(float) for k in np.unique(parts)]


def pack_polygons(per_particle):
    """Concatenate each particle's list of polygons into points, offsets, parts."""
    points, parts, offsets = [], [], [0]
    for polys in per_particle:
        for k, p in enumerate(polys):
            points.append(np.asarray(p, dtype=np.float32))
            parts.append(np.full(len(p), k, dtype=np.int16))
        offsets.append(offsets[-1] + sum(len(p) for p in polys))
    pts = np.concatenate(points) if points else np.empty((0, 2), np.float32)
    prt = np.concatenate(parts) if parts else np.empty(0, np.int16)
    return pts, np.asarray(offsets, dtype=np.int64), prt


@dataclass
class ParticleHistory:
    """Every frame's particles, in frame order, and how to save and load them (npz).

    ``model`` holds what a smoother needs to evaluate the transition density
    of the particles (plain JSON values: the basis, the dynamics, per key
    frame the noise scales); the history itself does not interpret it.
    """

    frames: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)

    def add(self, frame: FrameParticles):
        self.frames[frame.index] = frame

    def save(self, path: Path):
        arrays = {}
        for t, f in self.frames.items():
            for name in ("points", "offsets", "parts", "states", "log_weights", "ancestors"):
                arrays[f"{t}/{name}"] = getattr(f, name)
            arrays[f"{t}/meta"] = np.array([f.index, -1 if f.source is None else f.source])
        arrays["model"] = np.array(json.dumps(self.model))
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: Path) -> ParticleHistory:
        history = cls()
        with np.load(path) as data:
            if "model" in data.files:
                history.model = json.loads(str(data["model"]))
            frames = sorted({int(k.split("/")[0]) for k in data.files if "/" in k})
            for t in frames:
                index, source = (int(v) for v in data[f"{t}/meta"])
                history.add(
                    FrameParticles(
                        index=index,
                        source=None if source < 0 else source,
                        **{
                            n: data[f"{t}/{n}"]
                            for n in ("points", "offsets", "parts", "states", "log_weights", "ancestors")
                        },
                    )
                )
        return history
