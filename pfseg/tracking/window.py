"""The window of a frame the particles work in.

Every particle's level set lives on one rectangle around the object: the
union of the particles' regions grown by how far a contour can move in one
step, plus the reach of the signed distance.  Outside it every level set
is "outside, far" (+reach), so nothing is lost by not storing it, and the
cost of a step follows the object's size rather than the frame's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    """Rows ``r0:r1`` and columns ``c0:c1`` of a frame."""

    r0: int
    r1: int
    c0: int
    c1: int

    @classmethod
    def full(cls, shape):
        return cls(0, int(shape[0]), 0, int(shape[1]))

    @property
    def slices(self):
        return slice(self.r0, self.r1), slice(self.c0, self.c1)

    @property
    def origin(self):
        """(row, column) of the window's first pixel in the frame."""
        return np.array([self.r0, self.c0], dtype=float)

    @property
    def shape(self):
        return self.r1 - self.r0, self.c1 - self.c0

    def around(self, masks, margin, frame_shape):
        """The window holding every mask (given on this window) grown by ``margin``, clipped to the frame."""
        any_mask = np.asarray(masks).any(axis=0)
        if not any_mask.any():
            return self
        rows = np.flatnonzero(any_mask.any(axis=1))
        cols = np.flatnonzero(any_mask.any(axis=0))
        box = (self.r0 + rows[0], self.r0 + rows[-1] + 1, self.c0 + cols[0], self.c0 + cols[-1] + 1)
        return Window(*box).grown(margin, frame_shape)

    def grown(self, margin, frame_shape):
        """This window grown by ``margin`` pixels on every side, clipped to the frame."""
        m = int(np.ceil(margin))
        return Window(
            max(self.r0 - m, 0),
            min(self.r1 + m, int(frame_shape[0])),
            max(self.c0 - m, 0),
            min(self.c1 + m, int(frame_shape[1])),
        )

    def take(self, array, source, fill):
        """``array`` given on window ``source``, read on this window; pixels ``source`` lacks get ``fill``."""
        if source == self:
            return array
        out = np.full(self.shape, fill, dtype=array.dtype)
        r0, r1 = max(self.r0, source.r0), min(self.r1, source.r1)
        c0, c1 = max(self.c0, source.c0), min(self.c1, source.c1)
        if r0 < r1 and c0 < c1:
            out[r0 - self.r0 : r1 - self.r0, c0 - self.c0 : c1 - self.c0] = array[
                r0 - source.r0 : r1 - source.r0, c0 - source.c0 : c1 - source.c0
            ]
        return out

    def take_each(self, arrays, indices, source, fill) -> list:
        """``[self.take(arrays[i], source, fill) for i in indices]``, each distinct array read once.

        After resampling many particles share one level set: their copies
        are one array (every move returns a new one, none writes into it).
        """
        taken: dict = {}
        for i in indices:
            if id(arrays[i]) not in taken:
                taken[id(arrays[i])] = self.take(arrays[i], source, fill)
        return [taken[id(arrays[i])] for i in indices]

    def paste(self, array, frame_shape, fill):
        """``array`` given on this window, on the whole frame; the rest is ``fill``."""
        return Window.full(frame_shape).take(array, self, fill)


def step_window(boxes, last: Window, margin, frame_shape) -> Window:
    """The window of a filter step: the union of the particles' regions grown by how far the step moves them.

    ``boxes`` (N, 4) are the particles' (r0, r1, c0, c1) in frame
    coordinates (empty regions have r1 <= r0); ``margin(extent)`` is how
    far the step can move a contour point within ``extent`` pixels of the
    regions' centre, plus the level sets' reach.  Without any region the
    last window ``last`` is kept.
    """
    boxes = np.asarray(boxes)
    boxes = boxes[boxes[:, 1] > boxes[:, 0]]  # particles whose region is not empty
    if len(boxes) == 0:
        return last
    union = Window(int(boxes[:, 0].min()), int(boxes[:, 1].max()), int(boxes[:, 2].min()), int(boxes[:, 3].max()))
    extent = 0.5 * float(np.hypot(union.r1 - 1 - union.r0, union.c1 - 1 - union.c0))  # half the regions' diagonal
    return union.grown(margin(extent), frame_shape)
