"""Distances and reinitialisation, compiled: exact distances to polygon segments (dense and in a band),
the band's signed distance of a level set, and the scanline fill of polygons.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .contours import zero_segments


@njit(cache=True, nogil=True)
def _segment_box(ar, ac, br, bc, w, shape_r, shape_c):
    """Pixel rows and columns (inclusive) within ``w`` of a segment's bounding box, clipped to the grid."""
    r_lo = max(0, int(math.floor(min(ar, br))) - w)
    r_hi = min(shape_r - 1, int(math.ceil(max(ar, br))) + w)
    c_lo = max(0, int(math.floor(min(ac, bc))) - w)
    c_hi = min(shape_c - 1, int(math.ceil(max(ac, bc))) + w)
    return r_lo, r_hi, c_lo, c_hi


@njit(cache=True, nogil=True)
def band_distance(segments, shape_r, shape_c, width):
    """Unsigned distance to line segments, exact within ``width``, ``width`` beyond.

    ``segments`` is (S, 4) rows of (r0, c0, r1, c1); see :func:`_squared_distances_into`.
    """
    d2 = np.empty((shape_r, shape_c))
    _squared_distances_into(segments, d2, width)
    _sqrt_in_place(d2)
    return d2


@njit(cache=True, nogil=True, fastmath=True)
def _squared_distances_into(segments, d2, width):
    """``d2`` (M, N) set to the squared distance to line segments, exact within ``width``, ``width**2`` beyond.

    Each segment only visits the pixels of its bounding box grown by ``width``,
    so the cost scales with contour length times band area, not with the
    image area.  The inner loop keeps only a running minimum of squared
    distances, without branches, so it vectorises (2x faster than tracking
    which segment is nearest, as :func:`band_distance_values` must).
    """
    shape_r, shape_c = d2.shape
    _fill(d2, width * width)
    w = int(math.ceil(width))
    for s in range(segments.shape[0]):
        ar = segments[s, 0]
        ac = segments[s, 1]
        dr = segments[s, 2] - ar
        dc = segments[s, 3] - ac
        length2 = dr * dr + dc * dc
        inv = 1.0 / length2 if length2 > 0.0 else 0.0
        r_lo, r_hi, c_lo, c_hi = _segment_box(ar, ac, segments[s, 2], segments[s, 3], w, shape_r, shape_c)
        for i in range(r_lo, r_hi + 1):
            pr = i - ar
            for j in range(c_lo, c_hi + 1):
                pc = j - ac
                t = min(1.0, max(0.0, (pr * dr + pc * dc) * inv))
                er = pr - t * dr
                ec = pc - t * dc
                d2[i, j] = min(d2[i, j], er * er + ec * ec)


@njit(cache=True, nogil=True)
def band_distance_values(segments, values, shape_r, shape_c, width):
    """Unsigned distance to segments (as :func:`band_distance`) and the value at the nearest point.

    ``values`` (S, 2) are the values at each segment's two ends, interpolated
    linearly along it; pixels farther than ``width`` get distance ``width``
    and value 0.  Extends a quantity defined on the contour (a normal
    displacement) to the band around it, by closest point.  Squared
    distances are compared and one square root taken per pixel at the end
    (the same minimum: the root is monotonic and correctly rounded).
    """
    dist = np.empty((shape_r, shape_c))
    _fill(dist, width * width)
    val = np.zeros((shape_r, shape_c))
    w = int(math.ceil(width))
    for s in range(segments.shape[0]):
        ar = segments[s, 0]
        ac = segments[s, 1]
        br = segments[s, 2]
        bc = segments[s, 3]
        dr = br - ar
        dc = bc - ac
        length2 = dr * dr + dc * dc
        inv = 1.0 / length2 if length2 > 0.0 else 0.0
        r_lo, r_hi, c_lo, c_hi = _segment_box(ar, ac, br, bc, w, shape_r, shape_c)
        for i in range(r_lo, r_hi + 1):
            for j in range(c_lo, c_hi + 1):
                t = min(1.0, max(0.0, ((i - ar) * dr + (j - ac) * dc) * inv))
                er = i - (ar + t * dr)
                ec = j - (ac + t * dc)
                d2 = er * er + ec * ec
                if d2 < dist[i, j]:
                    dist[i, j] = d2
                    val[i, j] = (1.0 - t) * values[s, 0] + t * values[s, 1]
    _sqrt_in_place(dist)
    return dist, val


@njit(cache=True, nogil=True)
def _fill(a, value):
    """Every element of ``a`` (2-D) set to ``value``: by a loop, as ``np.full`` compiled its implementation for
    0.3 s on a first run for each of its signatures."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = value


@njit(cache=True, nogil=True)
def _sqrt_in_place(a):
    """``a`` (2-D) replaced by its square root: ``np.sqrt(a)`` would take a second window-sized array, whose
    fresh pages fault on their first write."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = math.sqrt(a[i, j])


@njit(cache=True, nogil=True)
def signed_distance(phi, width):
    """Signed distance to the zero level of ``phi`` (marching squares on ``phi``), exact within ``width``.

    The sign is ``phi``'s own, so the zero level stays where it was; beyond
    ``width`` the result is clamped to +-width.
    """
    out = np.empty(phi.shape)
    _squared_distances_to_level(phi, width, out)
    _signed_roots(phi, out, out)
    return out


@njit(cache=True, nogil=True)
def reinitialise_in_place(phi, width, scratch):
    """``phi`` replaced by :func:`signed_distance` ``(phi, width)``; ``scratch`` an array of its shape to work in.

    An evolution that reinitialises every few steps keeps one scratch array
    rather than a new window-sized result each time (new memory faults in
    on its first write).
    """
    _squared_distances_to_level(phi, width, scratch)
    _signed_roots(phi, scratch, phi)


@njit(cache=True, nogil=True)
def _squared_distances_to_level(phi, width, d2):
    """``d2`` set to the squared distance to ``phi``'s zero level, exact within ``width``, ``width**2`` beyond."""
    segments = zero_segments(phi, 0.0)
    if segments.shape[0] == 0:
        _fill(d2, width * width)
    else:
        _squared_distances_into(segments, d2, width)


@njit(cache=True, nogil=True)
def _signed_roots(phi, d2, out):
    """``out = sign(phi) sqrt(d2)`` (negative where ``phi < 0``); ``out`` may be ``phi`` or ``d2``, and ``d2``
    holds the roots afterwards.

    Two passes, not one: a single loop that reads and writes ``d2`` in place
    did not vectorise its square roots (6x slower, measured on a 160 x 158
    window).
    """
    _sqrt_in_place(d2)
    for i in range(phi.shape[0]):
        for j in range(phi.shape[1]):
            out[i, j] = -d2[i, j] if phi[i, j] < 0.0 else d2[i, j]


@njit(cache=True, nogil=True)
def band_of(phi, width):
    """Row and column indices (int64) of the pixels with |phi| < width, in raster order."""
    m, n = phi.shape
    count = 0
    for i in range(m):
        for j in range(n):
            if abs(phi[i, j]) < width:
                count += 1
    rows = np.empty(count, dtype=np.int64)
    cols = np.empty(count, dtype=np.int64)
    k = 0
    for i in range(m):
        for j in range(n):
            if abs(phi[i, j]) < width:
                rows[k] = i
                cols[k] = j
                k += 1
    return rows, cols


@njit(cache=True, nogil=True)
def fill_polygons(points, starts, shape_r, shape_c):
    """Pixels whose centre lies inside closed polygons (even-odd rule: a polygon inside another is a hole).

    ``points`` (P, 2) row/column vertices of all polygons concatenated,
    ``starts`` (n_polygons + 1,) their offsets.  A scanline fill: for each
    row, the crossings of its centre line with the edges, sorted, fill
    between pairs.
    """
    inside = np.zeros((shape_r, shape_c), dtype=np.bool_)
    P = points.shape[0]
    crossings = np.empty(P)
    for i in range(shape_r):
        y = float(i)
        count = 0
        for p in range(starts.shape[0] - 1):
            a, b = starts[p], starts[p + 1]
            for k in range(a, b):
                q = k + 1 if k + 1 < b else a
                r0, c0 = points[k, 0], points[k, 1]
                r1, c1 = points[q, 0], points[q, 1]
                # half-open in rows, so a vertex on the line counts once
                if (r0 <= y) != (r1 <= y):
                    crossings[count] = c0 + (y - r0) * (c1 - c0) / (r1 - r0)
                    count += 1
        if count < 2:
            continue
        xs = np.sort(crossings[:count])
        for k in range(0, count - 1, 2):
            lo = max(int(math.ceil(xs[k])), 0)
            hi = min(int(math.floor(xs[k + 1])), shape_c - 1)
            # a centre exactly on the right crossing is outside, as on the left it is inside
            if hi >= 0 and float(hi) == xs[k + 1]:
                hi -= 1
            for j in range(lo, hi + 1):
                inside[i, j] = not inside[i, j]
    return inside
