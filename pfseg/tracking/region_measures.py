"""What the filter measures of a particle's region: its difference from another, its centroid, polygons."""

from __future__ import annotations

import numpy as np

from ..levelset import extract_contours, kernels


def symmetric_difference(phi, other, hold=None):
    """d^2 between two contours: the area in pixels of the symmetric difference of their regions.

    With ``hold`` (uint8, non-zero where the image shows nothing) only the
    seen pixels count: where an occluder hides the contour, neither the
    data nor a move of the contour can be told apart, so they cost nothing.
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    other = np.ascontiguousarray(other, dtype=np.float64)
    if hold is None:
        return float(kernels.sign_differences(phi, other))
    return float(kernels.seen_sign_differences(phi, other, np.ascontiguousarray(hold, dtype=np.uint8)))


def centroid(phi):
    """(row, column) centroid of the region ``phi < 0``; None when it is empty."""
    n, sr, sc, _, _, _ = kernels.region_moments(np.ascontiguousarray(phi, dtype=np.float64))
    return np.array([sr, sc]) / n if n else None


def particle_polygons(phi, origin):
    """Closed zero-level polygons of one particle (last vertex not repeated), in frame coordinates."""
    return [c[:-1] + origin for c in extract_contours(phi) if len(c) >= 4]
