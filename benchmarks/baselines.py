"""What a user would script with scikit-image, each frame started from the previous frame's result."""

from __future__ import annotations

import numpy as np
from skimage.segmentation import (
    inverse_gaussian_gradient,
    morphological_chan_vese,
    morphological_geodesic_active_contour,
)

from pfseg.metrics import dice  # noqa: F401  (the benchmarks import it from here)

NUM_ITER = 50
WINDOW_MARGIN = 12


def mcv_whole_frame(frame, prev):
    return morphological_chan_vese(frame, NUM_ITER, init_level_set=prev, smoothing=1).astype(bool)


def mgac(frame, prev):
    gimage = inverse_gaussian_gradient(frame, alpha=100, sigma=2)
    return morphological_geodesic_active_contour(
        gimage, NUM_ITER, init_level_set=prev, smoothing=1, balloon=0, threshold="auto"
    ).astype(bool)


def mcv_window(frame, prev):
    rows, cols = np.nonzero(prev)
    out = np.zeros_like(prev, dtype=bool)
    if len(rows) == 0:
        return out
    r0, r1 = max(rows.min() - WINDOW_MARGIN, 0), min(rows.max() + WINDOW_MARGIN + 1, frame.shape[0])
    c0, c1 = max(cols.min() - WINDOW_MARGIN, 0), min(cols.max() + WINDOW_MARGIN + 1, frame.shape[1])
    out[r0:r1, c0:c1] = morphological_chan_vese(
        frame[r0:r1, c0:c1], NUM_ITER, init_level_set=prev[r0:r1, c0:c1], smoothing=1
    ).astype(bool)
    return out


def keep_first(frame, prev):
    """No segmentation at all: the outline of the first frame, kept. How much a case asks of the image."""
    return prev.copy()


BASELINES = {
    "skimage_mcv": mcv_whole_frame,
    "skimage_mgac": mgac,
    "skimage_mcv_window": mcv_window,
    "keep_first_mask": keep_first,
}


def run_baseline(fn, frames, keys):
    """A per-frame script over pfseg's key-frame schedule: each frame started from its source frame's mask."""
    from pfseg.tracking.schedule import schedule

    masks = [None] * len(frames)
    for target, source in schedule(len(frames), keys):
        masks[target] = np.asarray(keys[target], bool) if source is None else fn(frames[target], masks[source])
    return np.stack(masks)
