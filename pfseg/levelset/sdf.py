"""Signed distance functions: from masks, from polygons, and reinitialisation."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from . import kernels


def sdf_from_mask(mask):
    """Signed Euclidean distance of a mask (negative inside), zero level between pixel centres.

    Parameters
    ----------
    mask : (M, N) array_like of bool

    Returns
    -------
    (M, N) float64 ndarray
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    if not mask.any():
        return np.full(mask.shape, float(np.hypot(*mask.shape)))
    if mask.all():
        return np.full(mask.shape, -float(np.hypot(*mask.shape)))
    outside = ndimage.distance_transform_edt(~mask)
    inside = ndimage.distance_transform_edt(mask)
    return np.where(mask, -(inside - 0.5), outside - 0.5)


def sdf_from_polygons(polygons, shape):
    """Signed distance to closed polygons on a full grid (even-odd inside rule).

    Parameters
    ----------
    polygons : list of (P, 2) ndarray
        Row/column vertices, last vertex not repeated.
    shape : (int, int)

    Returns
    -------
    (M, N) float64 ndarray, negative inside.
    """
    if len(polygons) == 0:
        raise ValueError("need at least one polygon")
    # exact everywhere: the band's distance out to the frame's diagonal
    return band_sdf_from_polygons(polygons, shape, float(np.hypot(*shape)) + 1.0)


def band_sdf_from_polygons(polygons, shape, width, origin=(0.0, 0.0)):
    """Signed distance to closed polygons, exact within ``width`` and clamped beyond, on a window.

    Parameters
    ----------
    polygons : list of (P, 2) ndarray
        Row/column vertices in frame coordinates, last vertex not repeated.
    shape : (int, int)
        Shape of the window, whose pixel (0, 0) is at ``origin`` of the frame.
    width : float

    Returns
    -------
    (M, N) float64 ndarray, negative inside (even-odd rule over the polygons: a polygon inside another is a hole).
    Cost follows the polygons' length, not the window's area, except for one pass to fill the inside.
    """
    shape = (int(shape[0]), int(shape[1]))
    polys = []
    for p in polygons:
        p = np.asarray(p, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
            raise ValueError(f"each polygon must be (P, 2) with P >= 3, got shape {p.shape}")
        polys.append(p)
    if not polys:
        return np.full(shape, float(width))
    points = np.ascontiguousarray(np.vstack(polys))
    starts = np.cumsum([0] + [len(p) for p in polys]).astype(np.int64)
    inside = kernels.fill_polygons(points, starts, shape[0], shape[1])
    segments = np.vstack([np.hstack([p, np.roll(p, -1, axis=0)]) for p in polys])
    dist = kernels.band_distance(np.ascontiguousarray(segments), shape[0], shape[1], float(width))
    return np.where(inside, -dist, dist)


def contour_segments(phi, level=0.0):
    """(S, 4) array of the zero-level segments (r0, c0, r1, c1) of ``phi`` (marching squares)."""
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if phi.ndim != 2:
        raise ValueError(f"phi must be 2-D, got shape {phi.shape}")
    return kernels.zero_segments(phi, float(level))


def reinitialise(phi, width):
    """Signed distance to the zero level of ``phi``, exact within ``width`` pixels, clamped beyond.

    The zero level is found by marching squares on ``phi`` itself, so the
    sign of ``phi`` is the correct side of it everywhere; only distances
    are recomputed.  Cost grows with the contour length, not the image area.
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if phi.ndim != 2:
        raise ValueError(f"phi must be 2-D, got shape {phi.shape}")
    return kernels.signed_distance(phi, float(width))


def drop_specks(phi, min_area, width):
    """Remove inside components and holes smaller than ``min_area`` pixels, then reinitialise.

    Noise makes a band evolution grow one-pixel islands and pinholes; they
    cheat the energy and multiply the contours.  Returns ``phi`` itself
    when there is nothing to remove; elsewhere only the removed pixels
    change sign, so the rest of the zero level stays where it was.
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    flip, count = kernels.speck_pixels(phi, float(min_area))
    if count == 0:
        return phi
    moved = np.where(flip, np.where(phi < 0, 0.5, -0.5), phi)  # just across the zero level, on the other side
    return reinitialise(moved, width)


def area_preserving(mean_phi, area):
    """The weighted-mean level set shifted so that its region has the particles' typical ``area``.

    ``area`` is the particles' weighted median area: a mean would let a
    minority that leaked into clutter grow the estimate, and the shift would
    then add the pixels only those particles cover (a component of its own).

    Averaging the signed distances of particles that disagree in position
    erodes the region (a pixel is inside the mean only where most particles
    cover it deeply): with weak evidence the particles spread as the
    dynamics say, and the unshifted mean shrank the track to nothing while
    every particle kept its size.  The shift keeps the mean's shape and the
    particles' size; where they agree it is a fraction of a pixel.
    """
    k = int(round(area))
    flat = mean_phi.ravel()
    if k <= 0:
        return mean_phi - (flat.min() - 1.0)
    if k >= flat.size:
        return mean_phi - (flat.max() + 1.0)
    # the k-th smallest value and the next: the zero level between them holds exactly k pixels
    part = np.partition(flat, (k - 1, k))
    return mean_phi - 0.5 * (part[k - 1] + part[k])
