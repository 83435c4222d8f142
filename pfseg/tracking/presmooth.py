"""The frames the particles see: smoothed by a pixel or so, less for a thin key region."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..levelset import sdf_from_mask

# the particles' frames are smoothed by at most a third of the key region's inscribed radius, so a thin
# region (a sliver a few pixels across) keeps its contrast
PRESMOOTH_SHARE = 1.0 / 3.0


def presmooth_sigma(mask, largest):
    """Gaussian std (pixels) of the frames the particles see: ``largest``, or less for a thin key region.

    Smoothing by about a pixel takes the per-pixel noise down ~3.5x, so an
    occluder or clutter whose mean differs from the object's by half the
    contrast no longer passes for the object pixel by pixel (on the
    development seeds of the robust benchmark: occluder 0.72 -> 0.96 mean
    Dice, look-alike 0.89 -> 0.92, clutter 0.85 -> 0.88).
    """
    if largest <= 0:
        return 0.0
    inscribed = -float(sdf_from_mask(mask).min())  # the largest distance from the outline inside the region
    return float(min(largest, PRESMOOTH_SHARE * max(inscribed, 0.0)))


def presmoothed(image, sigma):
    """``image`` smoothed by a Gaussian of ``sigma`` pixels (itself when ``sigma`` is 0)."""
    if sigma <= 0:
        return image
    return ndimage.gaussian_filter(np.asarray(image, dtype=np.float64), sigma)
