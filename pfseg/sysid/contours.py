"""From masks to a deformation signal: contours at equal arclength, aligned, translation removed.

Each frame's outline (the largest component's outer boundary) is resampled
to M points at equal arclength, anticlockwise in (column, row); its
centroid is removed (the translation, reported apart); the starting point
is aligned with the previous frame's by the cyclic shift that minimises the
distance between the two point sets (one FFT cross-correlation).  The
deformation signal ``v_t = C_t - C_{t-1}`` is then taken as its component
along the previous contour's outward normal (tangential slippage along the
curve is not deformation), or whole, as the complex signal x + iy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..levelset import mask_polygons
from ..levelset.contour import closed_length, polygon_area, resample_closed

SIGNALS = ("normal", "complex")


@dataclass
class ContourSequence:
    """(T, M, 2) centred contours (row, column), the (T, 2) centroids, and per frame how many components the mask had."""

    points: np.ndarray
    centroids: np.ndarray
    components: list
    perimeters: np.ndarray


# the outline is taken at level 0.5 of the mask smoothed by this Gaussian (pixels): a pixel staircase is
# white noise across every harmonic of the contour and would swamp the residual power that sets K
OUTLINE_SIGMA = 1.0


def largest_outline(mask, sigma=OUTLINE_SIGMA):
    """The outer boundary of the largest 4-connected component of ``mask``, and the number of components.

    The boundary is the 0.5 level of the component (holes filled) smoothed
    by a Gaussian of ``sigma`` pixels: sub-pixel, without the staircase of
    the pixel edges.  Returns (polygon (P, 2) or None for an empty mask,
    component count).
    """
    from skimage import measure

    labels, n = ndimage.label(np.asarray(mask, bool))
    if n == 0:
        return None, 0
    sizes = np.bincount(labels.ravel())[1:]
    region = ndimage.binary_fill_holes(labels == (1 + int(np.argmax(sizes))))
    pad = int(np.ceil(3 * sigma)) + 2
    smooth = (
        ndimage.gaussian_filter(np.pad(region.astype(float), pad), sigma)
        if sigma > 0
        else np.pad(region.astype(float), pad)
    )
    contours = [c[:-1] - pad for c in measure.find_contours(smooth, 0.5) if len(c) >= 4]
    if not contours:
        return mask_polygons(region)[0], int(n)
    return max(contours, key=lambda p: abs(polygon_area(p))), int(n)


def _anticlockwise(points):
    return points if polygon_area(points) > 0 else points[::-1]


def aligned_shift(current, previous):
    """The cyclic shift s minimising sum |current[k + s] - previous[k]|^2 (both (M, 2), centred)."""
    z = current[:, 1] + 1j * current[:, 0]
    w = previous[:, 1] + 1j * previous[:, 0]
    # sum_k z[k + s] conj(w[k]) for every s, by the correlation theorem
    corr = np.fft.ifft(np.fft.fft(z) * np.conj(np.fft.fft(w)))
    return int(np.argmax(corr.real))


def contour_sequence(masks, M=None):
    """Contours of every frame resampled to M points (default: the median perimeter, at least 64).

    Raises ValueError when a frame's mask is empty.
    """
    outlines, counts = [], []
    for t, m in enumerate(masks):
        poly, n = largest_outline(m)
        if poly is None:
            raise ValueError(f"frame {t} has an empty mask: no contour to measure")
        outlines.append(_anticlockwise(poly))
        counts.append(n)
    perimeters = np.array([closed_length(p) for p in outlines])
    if M is None:
        M = max(64, int(round(np.median(perimeters))))
    if M < 8:
        raise ValueError(f"M must be >= 8, got {M}")
    points, centroids = [], []
    for poly in outlines:
        c = resample_closed(poly, M)
        centre = c.mean(axis=0)
        c = c - centre
        if points:
            c = np.roll(c, -aligned_shift(c, points[-1]), axis=0)
        points.append(c)
        centroids.append(centre)
    return ContourSequence(
        points=np.array(points), centroids=np.array(centroids), components=counts, perimeters=perimeters
    )


def outward_normals(points):
    """(M, 2) unit outward normals of an anticlockwise (in column, row) closed contour (M, 2)."""
    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    # positive shoelace area in (column, row): the outside lies left of travel in (row, column), at (-dc, dr)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return normal / np.maximum(np.hypot(*normal.T), 1e-12)[:, None]


def deformation_signal(seq: ContourSequence, signal="normal"):
    """(T - 1, M) deformation between consecutive contours: normal component (real) or x + iy (complex)."""
    if signal not in SIGNALS:
        raise ValueError(f"signal must be one of {SIGNALS}, got {signal!r}")
    v = np.diff(seq.points, axis=0)  # (T - 1, M, 2), translation already removed
    if signal == "complex":
        return v[..., 1] + 1j * v[..., 0]
    normals = np.array([outward_normals(p) for p in seq.points[:-1]])
    return np.sum(v * normals, axis=2)
