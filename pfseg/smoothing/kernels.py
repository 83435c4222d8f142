"""The smoother's compiled kernel: each pair of particles' residual between a contour moved by the
dynamics and the target particle's contour (the transition density of ``pfseg.smoothing.transition``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..levelset.kernels.interpolants import _spline_at, _trigonometric_at
from ..levelset.kernels.measures import _bilinear


@njit(cache=True, parallel=True)
def predicted_residuals(
    points,
    normals,
    s,
    ds,
    following,
    offsets,
    centres,
    kind,
    translations,
    y,
    second,
    freq,
    a,
    b,
    linear,
    dist,
    origin_r,
    origin_c,
    areas,
):
    """``d^2`` between every target contour j and every source contour i moved by j's state.

    Source contours i (``offsets`` (N_i + 1,) into the concatenated
    ``points``, outward ``normals``, arclength parameters ``s`` in [0, 1),
    arclength weights ``ds``, ``following`` the index of each vertex's
    successor in its polygon, region ``centres`` (N_i, 2)) are moved by the
    state of target j: ``kind`` 0 the normal displacement of a periodic
    spline (knots ``y[j]``, second derivatives ``second[j]``), 1 of a
    trigonometric interpolant (``freq``, ``a[j]``, ``b[j]``), 2 the affine
    map ``x -> c + linear[j] (x - c)`` about the source's centre; then
    translated by ``translations[j]``.  ``d^2`` is the integral over the
    moved contour of its distance to target j (``dist[j]``, an unsigned
    distance map whose pixel (0, 0) is at (origin_r, origin_c)) plus the
    difference of the two regions' areas (``areas[j]`` against the moved
    polygons' shoelace area), both in pixels: together they approximate
    the area of the symmetric difference.  Returns (N_i, N_j); each thread
    writes its own column.
    """
    Ni = offsets.shape[0] - 1
    Nj = translations.shape[0]
    out = np.empty((Ni, Nj))
    for j in prange(Nj):
        moved = np.empty((points.shape[0], 2))
        for i in range(Ni):
            for p in range(offsets[i], offsets[i + 1]):
                r = points[p, 0]
                c = points[p, 1]
                if kind == 2:
                    dr = r - centres[i, 0]
                    dc = c - centres[i, 1]
                    r = centres[i, 0] + linear[j, 0, 0] * dr + linear[j, 0, 1] * dc
                    c = centres[i, 1] + linear[j, 1, 0] * dr + linear[j, 1, 1] * dc
                else:
                    if kind == 0:
                        d = _spline_at(s[p], y[j], second[j])
                    else:
                        d = _trigonometric_at(s[p], freq, a[j], b[j])
                    r += d * normals[p, 0]
                    c += d * normals[p, 1]
                moved[p, 0] = r + translations[j, 0]
                moved[p, 1] = c + translations[j, 1]
            gap = 0.0
            area = 0.0
            for p in range(offsets[i], offsets[i + 1]):
                q = following[p]
                gap += ds[p] * _bilinear(dist[j], moved[p, 0] - origin_r, moved[p, 1] - origin_c)
                area += 0.5 * (moved[p, 0] * moved[q, 1] - moved[q, 0] * moved[p, 1])
            out[i, j] = gap + abs(areas[j] - area)
    return out
