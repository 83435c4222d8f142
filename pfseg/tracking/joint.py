"""Several objects tracked together: every object's tracker steps through the frames side by side.

Each object keeps its own tracker, key frames and schedule
(:func:`~pfseg.tracking.schedule.schedule`); :func:`run_joint` advances them one
step each in turn, so they work on the same frames at about the same time.
Each object's *tenure* of a pixel is for how many of its steps in a row the
pixel has been inside its estimate (an outline on a key frame: for ever,
the user drew it).  Two things couple the objects:

- always (alone: ``coupling="settle"``): a pixel two objects claim goes to the
  longer holder (a pixel newly claimed is more often a leak, or a tracker
  whose object left the view going over to its neighbour, than a move),
  then to the one whose particles cover it more (its probability), then
  to the object listed first; so no pixel carries two labels;
- ``coupling="outside"`` (the default) also shows each object's tracker the pixels the
  other objects have held for ``PAINT_TENURE`` steps or more (in their
  estimate of the same frame if already tracked, or their outline on a key
  frame, else of a neighbouring frame), less the object's own last
  estimate, filled with the object's own outside intensity (measured in a
  band around its last estimate).  To its likelihood those pixels are
  background, so a contour does not leak into a neighbour of the same
  intensity; what it held itself it keeps or loses by the image.

Measured against each object tracked alone in ``benchmarks/objects.py``
(``make bench-objects``).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .frame_result import Patch
from .schedule import ScheduledRun

COUPLINGS = ("outside", "settle")
# the tenure of an outline on a key frame: longer than any track's
KEY_TENURE = np.iinfo(np.uint16).max
# outside coupling shows an object the pixels its neighbours have held for at least this many steps in a row
PAINT_TENURE = 3


def run_joint(trackers, frames, keys: list, coupling: str = "outside", band: float = 6.0, progress=None) -> list:
    """Track several objects through ``frames`` together; one TrackResult per object, masks disjoint.

    Parameters
    ----------
    trackers : list of Tracker
        One per object, each with its own random generator.
    frames : sequence of (M, N) arrays
        Anything with ``len`` whose ``frames[t]`` is frame ``t``.
    keys : list of dict
        Each object's key frames ``{index: (M, N) bool}``.
    coupling : {"outside", "settle"}
        See the module's docstring.
    band : float
        Width in pixels of the band around an object where its outside intensity is measured.
    progress : callable(int), optional
        Called with 1 after every step of every object.
    """
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    if len(trackers) != len(keys):
        raise ValueError(f"need one key-frame dict per tracker, got {len(keys)} for {len(trackers)}")
    n = len(frames)
    runs = [ScheduledRun(tr, n, k) for tr, k in zip(trackers, keys)]
    # per object and frame: for how many of its steps in a row each pixel has been its (a Patch)
    tenures: list[dict] = [{} for _ in runs]
    while not all(r.done for r in runs):
        cached: dict = {}  # the frames of this round, each read once (a streamed frame is made when read)
        for j, run in enumerate(runs):
            if run.done:
                continue
            target, source = run.next_step
            if target not in cached:
                cached[target] = np.asarray(frames[target])
            image = cached[target]
            if coupling == "outside" and len(runs) > 1:
                own = _latest(run, target, source)
                others = _others(runs, tenures, j, target)
                # what this object held in its last estimate stays its own to keep or lose by the image: a
                # neighbour that leaked into it must not push it out
                if others is not None and (others & ~own).any():
                    image = outside_painted(image, others & ~own, own, band)
            result = run.advance(image)
            _resolve(runs, tenures, j, target, result)
            if progress is not None:
                progress(1)
    return [r.track_result(n) for r in runs]


def _latest(run: ScheduledRun, target: int, source):
    """An object's latest outline before its step to ``target``: its key outline there, or its source's mask."""
    if source is None:
        return np.asarray(run.keys[target], bool)
    return run.results[source].mask


def _others(runs, tenures, j: int, target: int):
    """The pixels the other objects have held for ``PAINT_TENURE`` steps or more in frame ``target``.

    In an object's estimate of ``target`` itself (or its outline there, on a
    key frame), else of a neighbouring frame it has tracked (the slice or
    frame before or after, as close as the schedule gives); an object
    tracked nowhere near ``target`` yet is left out: its estimate of a far
    frame says nothing of this one.  None when there are none.
    """
    union = None
    for k, other in enumerate(runs):
        if k == j:
            continue
        mask = None
        if target in other.keys:
            mask = np.asarray(other.keys[target], bool)
        else:
            near = [t for t in (target, target - 1, target + 1) if t in other.results]
            if near:
                # only what it has held for a while: a tracker whose object left the view and that went over
                # to this one holds each new pixel for a step or two, a neighbour its inside for many
                mask = _tenure(tenures, k, near[0], other.results[near[0]].mask.shape) >= PAINT_TENURE
        if mask is not None:
            union = mask.copy() if union is None else union | mask
    return None if union is None or not union.any() else union


def outside_painted(image, others, own, band: float):
    """``image`` with the pixels of ``others`` set to the outside intensity around ``own`` (both (M, N) bool).

    The outside intensity is the mean over the pixels within ``band`` of
    ``own`` that neither it nor ``others`` covers (the band the region
    statistics use); with no such pixels, over every pixel of neither.
    """
    image = np.asarray(image)
    free = ~(others | own)
    ring = _ring(own, int(np.ceil(band))) & free
    sel = ring if ring.any() else free
    if not sel.any():
        return image
    fill = image[sel].mean(dtype=np.float64)
    return np.where(others, image.dtype.type(fill), image)


def _ring(own, width: int):
    """Pixels within ``width`` of ``own`` (dilated on the object's box only: a frame-wide dilation per object
    and frame is the slow part on large frames)."""
    out = np.zeros(own.shape, bool)
    rows, cols = np.nonzero(own.any(axis=1))[0], np.nonzero(own.any(axis=0))[0]
    if len(rows) == 0:
        return out
    r0, r1 = max(rows[0] - width, 0), min(rows[-1] + width + 1, own.shape[0])
    c0, c1 = max(cols[0] - width, 0), min(cols[-1] + width + 1, own.shape[1])
    box = own[r0:r1, c0:c1]
    out[r0:r1, c0:c1] = ndimage.binary_dilation(box, iterations=width) & ~box
    return out


def _tenure(tenures, j: int, frame, shape) -> np.ndarray:
    patch = tenures[j].get(frame)
    return np.zeros(shape, np.uint16) if patch is None else patch.full()


def _resolve(runs, tenures, j: int, target: int, result) -> None:
    """Give each pixel that object ``j`` and an earlier-tracked object claim in ``target`` to one of them.

    The one that has held it for more of its steps in a row keeps it (an
    outline on a key frame counts as held for ever: the user drew it): a
    pixel newly claimed is more often a leak, or a tracker whose object left
    the view going over to its neighbour, than a move.  On a tie the one
    whose particles cover it more, then the object listed first.  Records
    every changed object's tenure of ``target``.
    """
    mask = result.mask
    if result.is_key:
        mine_t = np.where(mask, KEY_TENURE, 0).astype(np.uint16)
    else:
        before = _tenure(tenures, j, result.source, mask.shape)
        mine_t = np.where(mask, np.minimum(before.astype(np.int64) + 1, KEY_TENURE - 1), 0).astype(np.uint16)
    changed = False
    for k, other in enumerate(runs):
        if k == j or target not in other.results or not mask.any():
            continue
        theirs = other.results[target].mask
        both = mask & theirs
        if not both.any():
            continue
        their_t = _tenure(tenures, k, target, mask.shape)
        mine_p, their_p = _probability(result), _probability(other.results[target])
        tie = (mine_p > their_p) | ((mine_p == their_p) & (j < k))
        mine = (mine_t > their_t) | ((mine_t == their_t) & tie)
        theirs = theirs & ~(both & mine)
        mask = mask & ~(both & ~mine)
        other.results[target].mask = theirs
        tenures[k][target] = Patch.of(np.where(theirs, their_t, 0).astype(np.uint16))
        changed = True
    if changed:
        result.mask = mask
    tenures[j][target] = Patch.of(np.where(mask, mine_t, 0).astype(np.uint16))


def _probability(result):
    prob = result.probability
    return (result.mask * 255).astype(np.uint8) if prob is None else prob
