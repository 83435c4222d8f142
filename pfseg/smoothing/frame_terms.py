"""What a frame's image says of any contour, as the particle filter weighed it, rebuilt offline.

The smoother's moves (:mod:`pfseg.smoothing.moves`) propose contours the
filter never had, so they need the image energy the filter's weights came
from, for the frame as the particles saw it.  It is rebuilt from the config,
the frames and the track's masks, by the functions the filter itself uses:

- the key frame of a run fixes its flow (region means, evidence weight,
  presmoothing, and the intensities past which a pixel is an occluder's:
  :func:`~pfseg.tracking.filter_step.key_flow`);
- each frame's region means, unless fixed at the key frame, are measured
  around the run's last estimate (the tracked mask of the frame before);
- an occluder's pixels are made neutral and held
  (:func:`~pfseg.tracking.occlusion.neutral_frame`).

Not rebuilt: illumination fields (``energy.illumination: field``), which
the filter fitted frame by frame; :func:`pfseg.config.rebuildable` says so.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..config import Config, rebuildable
from ..levelset import Flow, edges_for, energy, region_stats, reinitialise, sdf_from_mask
from ..tracking.filter_step import MIN_SPECK_PX, SPECK_SHARE, key_flow
from ..tracking.occlusion import neutral_frame
from ..tracking.particle_work import mode_tracking_settings
from ..tracking.presmooth import presmoothed
from ..tracking.region_measures import symmetric_difference
from ..tracking.shape import ShapeMemory
from ..tracking.tracker import flow_from_config
from ..tracking.window import Window


@dataclass(frozen=True)
class FrameTerms:
    """One frame as the particles saw it: the presmoothed, neutralised frame (M, N), its flow, edges and held pixels.

    ``shape`` is the run's shape memory, ``rotation`` the track's pose
    rotation at this frame (which half turn the key shape is carried at),
    ``shape_weight`` the memory's weight (``tracker.shape_weight``).
    """

    image: np.ndarray
    flow: Flow
    edges: tuple | None
    hold: np.ndarray | None  # (M, N) uint8, non-zero on an occluder's pixels; None where there is none
    shape: ShapeMemory | None = None
    rotation: float = 0.0
    shape_weight: float = 0.0
    size: float = 0.0  # the size the object is believed to have: the track's area at the frame before

    def on(self, box) -> FrameTerms:
        """The terms on the window ``box`` = (r0, r1, c0, c1) (the shape memory is left out: it needs the frame)."""
        r0, r1, c0, c1 = box
        cut = (slice(r0, r1), slice(c0, c1))
        edges = None if self.edges is None else tuple(np.ascontiguousarray(e[cut]) for e in self.edges)
        hold = None if self.hold is None else np.ascontiguousarray(self.hold[cut])
        return FrameTerms(np.ascontiguousarray(self.image[cut]), self.flow, edges, hold)

    def energy(self, phi) -> float:
        """E(Y, C) of the zero level of ``phi`` (on these terms' window), the region sum over the whole window."""
        box = (0, self.image.shape[0], 0, self.image.shape[1])
        return float(energy(self.image, phi, self.flow, edges=self.edges, window=box, hold=self.hold)["total"])

    def cost(self, phi, box=None) -> float:
        """The filter's cost of a contour apart from its motion: ``E + lambda d^2(C, T C_key)``.

        ``phi`` is on the window ``box`` = (r0, r1, c0, c1) of this frame
        (default: the whole frame), which must hold the contour and its
        carried key shape.  The region energy is that of the box less that
        of the box with no region in it: the same for any box holding the
        contour, so contours measured on different boxes compare.  The key
        shape is carried to the contour's own affine pose, as the filter
        carries it; a region gone differs from the key shape by all of it,
        at the size the object was believed to have (as the filter charges it).
        """
        box = (0, self.image.shape[0], 0, self.image.shape[1]) if box is None else tuple(int(b) for b in box)
        on = self.on(box)
        total = on.energy(phi) - on.energy(np.ones_like(phi))
        if self.shape is None or self.shape_weight <= 0:
            return total
        carried, _ = self.shape.carried(phi, self.rotation, Window(*box))
        if carried is None:
            return total + self.shape_weight * self.size
        return total + self.shape_weight * symmetric_difference(phi, carried, on.hold)


def speck_area(key_mask) -> float:
    """The islands and holes below which a contour's parts are noise, as the filter has them for a key frame."""
    return max(MIN_SPECK_PX, SPECK_SHARE * float(np.count_nonzero(key_mask)))


class ImageTerms:
    """Every frame's :class:`FrameTerms`, built when first asked for and kept for the frame asked last.

    Parameters
    ----------
    config : Config
        The track's config.
    frames : (T, M, N) ndarray
        The frames, as read (before presmoothing).
    key_masks : dict
        Key frame index -> its outline.
    tracked_masks : (T, M, N) bool ndarray
        The track's masks: the last estimate each frame's region means were measured around.
    """

    def __init__(self, config: Config, frames, key_masks: dict, tracked_masks):
        reason = rebuildable(config)
        if reason is not None:
            raise ValueError(f"the image terms cannot be rebuilt offline under {reason}")
        self.config, self.frames, self.tracked = config, frames, tracked_masks
        base = flow_from_config(config, fixed_means=(0.0, 1.0))
        self.keys = {int(k): key_flow(base, config.energy, frames[int(k)], m) for k, m in key_masks.items()}
        reach = mode_tracking_settings(config, True).reach
        self.shapes = {
            int(k): ShapeMemory(reinitialise(sdf_from_mask(m), reach), m, reach)
            for k, m in key_masks.items()
            if np.any(m)
        }
        self.rotations: dict[tuple[int, int], float] = {}  # (key, frame) -> the track's pose rotation there
        self._last: tuple | None = None

    def rotations_along(self, run) -> None:
        """The track's pose rotations along a run (its key frame first), each from the one before."""
        for source, index in zip(run[:-1], run[1:]):
            self.rotation(index, source, run[0])

    def rotation(self, index: int, source: int, key: int) -> float:
        """The pose rotation of the track's mask at ``index``, the half turn closest to its source's.

        The source's must be known (:meth:`rotations_along` the run); else it is taken as 0.
        """
        if index == key or (key, index) in self.rotations:
            return self.rotations.get((key, index), 0.0)
        previous = self.rotations.get((key, source), 0.0)
        pose = self.shapes[key].pose(self.tracked[index], previous) if key in self.shapes else None
        self.rotations[(key, index)] = previous if pose is None else float(pose[2])
        return self.rotations[(key, index)]

    def frame(self, index: int, source: int, key: int) -> FrameTerms:
        """Frame ``index`` of the run from ``key``, reached from frame ``source``."""
        if self._last is not None and self._last[0] == (index, source, key):
            return self._last[1]
        kf = self.keys[int(key)]
        image = presmoothed(self.frames[index], kf.presmooth)
        flow = kf.flow
        if flow.stats != "fixed":  # measured around the last estimate, as the filter did
            last = sdf_from_mask(self.tracked[source])
            c_in, c_out, spread = region_stats(image, last, flow)
            flow = replace(flow, stats="fixed", fixed_means=(c_in, c_out), fixed_spread=spread)
        edges = edges_for(image, flow)
        image, hold = neutral_frame(np.asarray(image, dtype=np.float64), flow, kf.explained)
        shape = self.shapes.get(int(key))
        rotation = self.rotation(index, source, key)
        size = float(np.count_nonzero(self.tracked[source])) or (0.0 if shape is None else float(shape.area))
        terms = FrameTerms(image, flow, edges, hold, shape, rotation, self.config.tracker.shape_weight, size)
        self._last = ((index, source, key), terms)
        return terms
