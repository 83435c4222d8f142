"""What a tracker returns: a frame's result, its mask and probability kept as the box around the object."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
