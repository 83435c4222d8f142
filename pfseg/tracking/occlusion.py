"""What an occluder hides: its pixels made neutral, the share of the outline on them, the size believed."""

from __future__ import annotations

import numpy as np

from ..levelset import kernels
from ..levelset.energy import neutralised


def held_share(estimate, window, hold):
    """Share of the last estimate's outline on ``hold`` pixels (no evidence there); 0 without them.

    ``estimate`` is the last estimate's level set on the whole frame,
    ``hold`` (on ``window``) the pixels no region explains, or None.
    """
    if hold is None:
        return 0.0
    est = np.ascontiguousarray(estimate[window.slices])
    length, held = kernels.length_and_edge(est, np.ascontiguousarray(hold, dtype=np.float64), True)
    return float(held / length) if length > 0 else 0.0


def remembered_size(size, area, share):
    """The believed area after an estimate of ``area`` whose outline is ``share`` unseen (geometric blend).

    Where the image shows the outline the estimate sets the size; where an
    occluder hides it the size is kept, so the hidden part is not lost
    along with the view of it.
    """
    if area <= 0:
        return size
    if size <= 0:
        return area
    return float(np.exp((1.0 - share) * np.log(area) + share * np.log(size)))


def neutral_frame(frame, flow, explained):
    """The frame with what the key frame did not show (an occluder) made neutral, and those pixels (uint8 or None).

    There the hidden contour follows its prior (``energy.occlusion``); ``explained`` is the key frame's
    :class:`~pfseg.levelset.energy.Explained` range, None when the occlusion handling is off.
    """
    if explained is None:
        return frame, None
    frame, hold = neutralised(frame, *flow.fixed_means, explained)
    return frame, (hold.astype(np.uint8) if hold.any() else None)
