"""Moves of a level set, compiled: affine warps (bilinear), the deformation basis's normal displacement
and the affine basis's move, each followed by the band's signed distance.

Bilinear warps hand-written rather than ``scipy.ndimage.affine_transform``: called per particle from
worker threads without the GIL.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .contours import arclength_segments
from .distance import band_distance_values, reinitialise_in_place, signed_distance
from .interpolants import interpolant_values
from .measures import _bilinear, region_moments


@njit(cache=True, nogil=True)
def warp_affine(phi, m00, m01, m10, m11, off_r, off_c, clamp, out_r, out_c):
    """``out[x] = phi(M x + off)`` on an (out_r, out_c) grid, bilinear, clamped to [-clamp, clamp].

    ``M = [[m00, m01], [m10, m11]]`` maps output (row, column) to input
    coordinates; samples outside the input grid take the nearest border value.
    """
    out = np.empty((out_r, out_c))
    for i in range(out_r):
        for j in range(out_c):
            v = _bilinear(phi, m00 * i + m01 * j + off_r, m10 * i + m11 * j + off_c)
            out[i, j] = min(clamp, max(-clamp, v))
    return out


@njit(cache=True, nogil=True)
def deform_move(phi, reach, t_r, t_c, deform, spline, y, second, freq, a, b):
    """The zero level of ``phi`` moved along its normal by a periodic interpolant of arclength, then translated.

    One call for all of :class:`~pfseg.tracking.bases.DeformBasis`'s move:
    :func:`arclength_segments`, the interpolant (:func:`interpolant_values`)
    at every segment end when ``deform``, :func:`moved_level_set`, a
    translation by (t_r, t_c) (:func:`warp_affine`) and
    :func:`signed_distance` out to ``reach``.  A level set without a zero
    level comes back as a copy.
    """
    segments, params = arclength_segments(phi, reach)
    if segments.shape[0] == 0:
        return phi.copy()
    m, n = phi.shape
    if not deform and t_r == 0.0 and t_c == 0.0:
        return signed_distance(phi, reach)
    if deform:
        # the displacement map, once used, is the reinitialisation's scratch: one window-sized array fewer (new
        # memory faults in on its first write)
        ends = interpolant_values(params.ravel(), spline, y, second, freq, a, b).reshape((-1, 2))
        moved, scratch = _moved_and_displacement(phi, segments, ends, reach)
    else:
        moved, scratch = phi, np.empty((m, n))
    if t_r != 0.0 or t_c != 0.0:  # a new array: ``moved`` is never the caller's ``phi`` below
        moved = warp_affine(moved, 1.0, 0.0, 0.0, 1.0, -t_r, -t_c, reach, m, n)
    reinitialise_in_place(moved, reach, scratch)
    return moved


@njit(cache=True, nogil=True)
def affine_move(phi, m00, m01, m10, m11, t_r, t_c, reach):
    """The region ``phi < 0`` mapped by x -> c + M (x - c) + t about its centroid c, as a signed distance.

    ``[[m00, m01], [m10, m11]]`` is the inverse of M.  An empty region comes back as a copy.
    """
    count, sr, sc, _, _, _ = region_moments(phi)
    if count == 0:
        return phi.copy()
    cr = sr / count
    cc = sc / count
    # out[x] = phi(Minv (x - c - t) + c)
    off_r = cr - (m00 * (cr + t_r) + m01 * (cc + t_c))
    off_c = cc - (m10 * (cr + t_r) + m11 * (cc + t_c))
    moved = warp_affine(phi, m00, m01, m10, m11, off_r, off_c, reach, phi.shape[0], phi.shape[1])
    return signed_distance(moved, reach)


@njit(cache=True, nogil=True)
def moved_level_set(phi, segments, values, width):
    """``sign(phi) * dist - disp``: the zero level moved along its normal by ``values`` (outwards positive).

    ``dist`` and ``disp`` are :func:`band_distance_values` of the zero-level
    ``segments`` with ``values`` at their ends.
    """
    return _moved_and_displacement(phi, segments, values, width)[0]


@njit(cache=True, nogil=True)
def _moved_and_displacement(phi, segments, values, width):
    """(:func:`moved_level_set`, the displacement map it subtracted)."""
    dist, disp = band_distance_values(segments, values, phi.shape[0], phi.shape[1], width)
    m, n = phi.shape
    for i in range(m):
        for j in range(n):
            d = -dist[i, j] if phi[i, j] < 0.0 else dist[i, j]
            dist[i, j] = d - disp[i, j]
    return dist, disp
