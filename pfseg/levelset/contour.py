"""Contours as polygons: extraction by marching squares, equal-arclength resampling."""

from __future__ import annotations

import numpy as np

from . import kernels


def extract_contours(phi, level=0.0):
    """Closed and open zero-level polylines of ``phi``.

    Parameters
    ----------
    phi : (M, N) ndarray
        Level set (negative inside) or a 0/1 mask with ``level=0.5``.

    Returns
    -------
    list of (P, 2) ndarray
        Row/column vertices in pixel coordinates.  Closed curves repeat their
        first vertex at the end; every curve has the region below ``level``
        on its left, as scikit-image's ``find_contours`` (which this
        matches, several times faster: :func:`kernels.zero_contours`).
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if phi.ndim != 2:
        raise ValueError(f"phi must be 2-D, got shape {phi.shape}")
    points, starts, _ = kernels.zero_contours(phi, float(level))
    return [points[a:b] for a, b in zip(starts[:-1], starts[1:])]


def mask_polygons(mask, min_points=3):
    """Closed outlines of a mask (outer boundaries and holes), as row/column polygons.

    The mask is padded by one pixel so that regions touching the image
    border still give closed polygons (running along the pixel edge, at
    -0.5 or size - 0.5); the last vertex is not repeated.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    from skimage import measure  # its saddle rule (diagonal pixels apart) suits masks

    padded = np.pad(mask.astype(float), 1)
    polys = []
    for c in measure.find_contours(padded, 0.5):
        c = c[:-1] - 1.0 if np.allclose(c[0], c[-1]) else c - 1.0
        if len(c) >= min_points:
            polys.append(c)
    return polys


def closed_length(points):
    """Perimeter of a closed polygon (P, 2)."""
    points = np.asarray(points, dtype=float)
    return float(np.sum(np.hypot(*(np.roll(points, -1, axis=0) - points).T)))


def resample_closed(points, n):
    """Resample a closed polygon to ``n`` points equally spaced in arclength.

    Parameters
    ----------
    points : (P, 2) ndarray
        Vertices, last vertex not repeated.
    n : int
        Number of output points (>= 3).

    Returns
    -------
    (n, 2) ndarray
        Starting at ``points[0]``, in the same orientation.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
        raise ValueError(f"points must be (P, 2) with P >= 2, got shape {points.shape}")
    if n < 3:
        raise ValueError(f"n must be >= 3, got {n}")
    closed = np.vstack([points, points[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(points[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


def polygon_area(points):
    """Signed area (shoelace) of a row/column polygon; positive when counter-clockwise in (col, row)."""
    r, c = np.asarray(points, dtype=float).T
    return 0.5 * float(np.dot(c, np.roll(r, -1)) - np.dot(r, np.roll(c, -1)))
