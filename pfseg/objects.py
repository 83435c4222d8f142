"""Several objects in one run: which of them see each other, and no pixel given to two of them.

An ``--init`` whose mask or label volume holds several non-zero values
outlines one object per value (:func:`pfseg.init.initial_objects`).  Each
object has its own tracker, random generator (seeded with the run's seed, so
an object meets the draws it would meet alone and differs from its
single-object track only by the coupling), key frames and particle history.
Objects outlined on one slice each are stepped side by side
(:func:`pfseg.tracking.joint.run_joint`, :func:`stepped_jointly`); objects
bridged between outlines are tracked each on its own and kept disjoint
here.  One object is the case of one: nothing here changes it.
"""

from __future__ import annotations

import numpy as np

from .tracking.bridge import bridges
from .tracking.joint import outside_painted


def stepped_jointly(config, keys: list) -> bool:
    """Whether the objects with key frames ``keys`` (each object's key frame indices) are stepped side by side.

    One object is tracked alone; several are stepped together unless
    ``tracker.bridging: both_ends`` fills some object between two outlines
    (a bridge is held to the shape its keys imply, so each object is then
    tracked on its own and the masks made disjoint after).
    """
    if len(keys) == 1:
        return False
    return not (config.tracker.bridging == "both_ends" and any(bridges(k) for k in keys))


def saw_others(config, keys: list) -> bool:
    """Whether each object's tracker saw the other objects painted into its frames (``coupling: outside``)."""
    return stepped_jointly(config, keys) and config.init.coupling == "outside"


class PaintedFrames:
    """An object's frames as its tracker saw them under ``coupling: outside``, made when read.

    Frame ``t`` has the pixels the other objects' tracked masks hold filled
    with the object's own outside intensity around its tracked mask
    (:func:`~pfseg.tracking.joint.outside_painted`): the offline stand-in for
    what the filter painted, which was the pixels the others had held for a
    few steps.  What the smoother's moves re-evaluate the image on.
    """

    def __init__(self, frames, own, others, band: float):
        self.frames, self.own, self.others, self.band = frames, own, others, band

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, t):
        t = int(t)
        image = np.asarray(self.frames[t])
        others = self.others[t] & ~self.own[t]
        return outside_painted(image, others, self.own[t], self.band) if others.any() else image


def probability_of(frame) -> np.ndarray:
    """A frame's probability map (0-255), or its mask as one where the tracker keeps none."""
    p = frame.probability
    return (frame.mask * 255).astype(np.uint8) if p is None else p


# above any probability (0-255): an outline drawn on a key frame is never cut
KEY_PRIORITY = 256


def disjoint(masks, probabilities, key_frames=None) -> list:
    """Each object's (T, M, N) masks with every pixel two claim given to the more probable (first on a tie).

    ``key_frames`` (one iterable per object): on those frames the object's outline wins every pixel.
    One object's masks are returned as they are.
    """
    masks = [np.asarray(m, bool).copy() for m in masks]
    if len(masks) == 1:
        return masks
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
