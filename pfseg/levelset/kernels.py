"""Numba kernels of the level-set core.

Plain loops over pixels or segments, compiled with ``cache=True``.  Every
kernel has a NumPy reference in ``tests/levelset`` and is checked against
it.  Kernels take arrays of the dtypes their drivers guarantee
(float64 images and level sets, int64 index lists) and never allocate more
than their output; validation lives in the drivers.

Sign convention: the level set ``phi`` is negative inside the region.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQUARED, LORENTZIAN, LECLERC, TRUNCATED = 0, 1, 2, 3
POTENTIAL_CODES = {"squared": SQUARED, "lorentzian": LORENTZIAN, "leclerc": LECLERC, "truncated": TRUNCATED}


@njit(cache=True)
def rho(s, kind, scale):
    """Error potential of a residual ``s``; ``scale`` is sigma (or tau)."""
    s2 = s * s
    if kind == SQUARED:
        return s2
    if kind == LORENTZIAN:
        return math.log(1.0 + s2 / (2.0 * scale * scale))
    if kind == LECLERC:
        return 1.0 - math.exp(-s2 / (scale * scale))
    return min(s2, scale * scale)


@njit(cache=True, nogil=True)
def _closest_on_segment(pr, pc, ar, ac, br, bc):
    """Distance from (pr, pc) to segment a-b and the parameter t in [0, 1] of the closest point."""
    dr = br - ar
    dc = bc - ac
    length2 = dr * dr + dc * dc
    t = 0.0
    if length2 > 0.0:
        t = ((pr - ar) * dr + (pc - ac) * dc) / length2
        t = min(1.0, max(0.0, t))
    er = pr - (ar + t * dr)
    ec = pc - (ac + t * dc)
    return math.sqrt(er * er + ec * ec), t


@njit(cache=True)
def polygon_sdf_dense(points, starts, shape_r, shape_c):
    """Signed distance to a set of closed polygons on a full grid.

    ``points`` is (P, 2) row/column vertices of all polygons concatenated,
    ``starts`` (n_polygons + 1,) the offsets of each polygon in ``points``.
    Inside is decided by the even-odd rule over all polygons, so a polygon
    inside another makes a hole.
    """
    out = np.empty((shape_r, shape_c))
    n_poly = starts.shape[0] - 1
    for i in range(shape_r):
        for j in range(shape_c):
            best = np.inf
            inside = False
            for p in range(n_poly):
                a = starts[p]
                b = starts[p + 1]
                n = b - a
                for k in range(n):
                    ar = points[a + k, 0]
                    ac = points[a + k, 1]
                    br = points[a + (k + 1) % n, 0]
                    bc = points[a + (k + 1) % n, 1]
                    d = _closest_on_segment(i, j, ar, ac, br, bc)[0]
                    if d < best:
                        best = d
                    # crossing number along +column from (i, j)
                    if (ar > i) != (br > i):
                        cross = ac + (i - ar) * (bc - ac) / (br - ar)
                        if j < cross:
                            inside = not inside
            out[i, j] = -best if inside else best
    return out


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

    ``segments`` is (S, 4) rows of (r0, c0, r1, c1).  Each segment only visits
    the pixels of its bounding box grown by ``width``, so the cost scales
    with contour length times band area, not with the image area.
    """
    return band_distance_values(segments, np.zeros((segments.shape[0], 2)), shape_r, shape_c, width)[0]


@njit(cache=True)
def curvature_at(phi, i, j):
    """Mean curvature div(grad phi / |grad phi|) at (i, j), central differences, clipped to [-1, 1]."""
    m, n = phi.shape
    ip = min(i + 1, m - 1)
    im = max(i - 1, 0)
    jp = min(j + 1, n - 1)
    jm = max(j - 1, 0)
    pr = 0.5 * (phi[ip, j] - phi[im, j])
    pc = 0.5 * (phi[i, jp] - phi[i, jm])
    prr = phi[ip, j] - 2.0 * phi[i, j] + phi[im, j]
    pcc = phi[i, jp] - 2.0 * phi[i, j] + phi[i, jm]
    prc = 0.25 * (phi[ip, jp] - phi[ip, jm] - phi[im, jp] + phi[im, jm])
    g2 = pr * pr + pc * pc
    kappa = (prr * pc * pc - 2.0 * pr * pc * prc + pcc * pr * pr) / (g2 + 1e-10) ** 1.5
    return min(1.0, max(-1.0, kappa)), pr, pc, math.sqrt(g2)


@njit(cache=True, nogil=True)
def band_speed(phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm,
               w_region, w_edge, mu, balloon, anchor, anchor_weight):
    """Level-set velocity ``d phi / dt`` at the band pixels ``(rows[k], cols[k])``.

    ``phi_t = |grad phi| (w_region F + mu kappa + w_edge g (kappa - balloon))
    + w_edge grad g . grad phi - anchor_weight (phi - anchor)`` with the
    normalised region force ``F = clip((rho(Y - c_in) - rho(Y - c_out)) / norm, -1, 1)``:
    gradient descent on the Chan-Vese + length + geodesic energy for a level
    set that is negative inside, plus the pull ``d^2(C, C_hat) / Delta_r``
    towards an anchor level set (the sampled contour of mode tracking).
    """
    out = np.empty(rows.shape[0])
    for k in range(rows.shape[0]):
        i = rows[k]
        j = cols[k]
        kappa, pr, pc, grad = curvature_at(phi, i, j)
        force = mu * kappa
        if w_region > 0.0:
            y = image[i, j]
            f = (rho(y - c_in, potential, scale) - rho(y - c_out, potential, scale)) / norm
            force += w_region * min(1.0, max(-1.0, f))
        advect = 0.0
        if w_edge > 0.0:
            force += w_edge * g[i, j] * (kappa - balloon)
            advect = w_edge * (g_r[i, j] * pr + g_c[i, j] * pc)
        out[k] = force * grad + advect
        if anchor_weight > 0.0:
            out[k] -= anchor_weight * (phi[i, j] - anchor[i, j])
    return out


@njit(cache=True, nogil=True)
def apply_update(phi, rows, cols, speed, dt, clamp):
    """phi[band] += dt * speed, clamped to [-clamp, clamp] (in place)."""
    for k in range(rows.shape[0]):
        v = phi[rows[k], cols[k]] + dt * speed[k]
        phi[rows[k], cols[k]] = min(clamp, max(-clamp, v))


@njit(cache=True, nogil=True)
def band_steps(phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm,
               w_region, w_edge, mu, balloon, anchor, anchor_weight, dt, clamp, n_steps):
    """``n_steps`` explicit steps of :func:`band_speed` + :func:`apply_update` on one band, in place.

    One call instead of 2 * n_steps from Python: no interpreter work and no
    GIL between steps, so particles evolved in threads really run side by side.
    """
    for _ in range(n_steps):
        speed = band_speed(phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm,
                           w_region, w_edge, mu, balloon, anchor, anchor_weight)
        apply_update(phi, rows, cols, speed, dt, clamp)


@njit(cache=True, nogil=True)
def region_energy(image, phi, c_in, c_out, potential, scale, band):
    """Sum of rho(Y - c_in) inside and rho(Y - c_out) outside, over pixels with |phi| < band."""
    total = 0.0
    m, n = phi.shape
    for i in range(m):
        for j in range(n):
            p = phi[i, j]
            if p < band and p > -band:
                y = image[i, j]
                if p < 0.0:
                    total += rho(y - c_in, potential, scale)
                else:
                    total += rho(y - c_out, potential, scale)
    return total


@njit(cache=True, nogil=True)
def window_energy(image, phi, c_in, c_out, potential, scale, r0, r1, c0, c1):
    """Sum of rho(Y - c_in) inside and rho(Y - c_out) outside over rows r0:r1, columns c0:c1.

    Unlike :func:`region_energy` the pixel set does not depend on the
    contour, so energies of different contours on the same window compare
    fairly (a band sum favours shorter contours: fewer pixels).
    """
    total = 0.0
    for i in range(r0, r1):
        for j in range(c0, c1):
            y = image[i, j]
            if phi[i, j] < 0.0:
                total += rho(y - c_in, potential, scale)
            else:
                total += rho(y - c_out, potential, scale)
    return total


@njit(cache=True, nogil=True)
def band_distance_values(segments, values, shape_r, shape_c, width):
    """Unsigned distance to segments (as :func:`band_distance`) and the value at the nearest point.

    ``values`` (S, 2) are the values at each segment's two ends, interpolated
    linearly along it; pixels farther than ``width`` get distance ``width``
    and value 0.  Extends a quantity defined on the contour (a normal
    displacement) to the band around it, by closest point.
    """
    dist = np.full((shape_r, shape_c), width)
    val = np.zeros((shape_r, shape_c))
    w = int(math.ceil(width))
    for s in range(segments.shape[0]):
        ar = segments[s, 0]
        ac = segments[s, 1]
        br = segments[s, 2]
        bc = segments[s, 3]
        r_lo, r_hi, c_lo, c_hi = _segment_box(ar, ac, br, bc, w, shape_r, shape_c)
        for i in range(r_lo, r_hi + 1):
            for j in range(c_lo, c_hi + 1):
                d, t = _closest_on_segment(i, j, ar, ac, br, bc)
                if d < dist[i, j]:
                    dist[i, j] = d
                    val[i, j] = (1.0 - t) * values[s, 0] + t * values[s, 1]
    return dist, val


@njit(cache=True, nogil=True)
def warp_affine(phi, m00, m01, m10, m11, off_r, off_c, clamp):
    """``out[x] = phi(M x + off)`` by bilinear interpolation, clamped to [-clamp, clamp].

    ``M = [[m00, m01], [m10, m11]]`` maps output (row, column) to input
    coordinates; samples outside the grid take the nearest border value.
    """
    m, n = phi.shape
    out = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            r = m00 * i + m01 * j + off_r
            c = m10 * i + m11 * j + off_c
            r = min(max(r, 0.0), m - 1.0)
            c = min(max(c, 0.0), n - 1.0)
            r0 = min(int(r), m - 2) if m > 1 else 0
            c0 = min(int(c), n - 2) if n > 1 else 0
            fr = r - r0
            fc = c - c0
            v = ((1 - fr) * (1 - fc) * phi[r0, c0] + (1 - fr) * fc * phi[r0, c0 + 1]
                 + fr * (1 - fc) * phi[r0 + 1, c0] + fr * fc * phi[r0 + 1, c0 + 1])
            out[i, j] = min(clamp, max(-clamp, v))
    return out


@njit(cache=True, nogil=True)
def _edge_point(a, b, level):
    return (level - a) / (b - a)


@njit(cache=True, nogil=True)
def _cell_segments(phi, i, j, level, out, k):
    """Write the marching-squares segments of cell (i, j) into out[k:], return the new k."""
    ul = phi[i, j]
    ur = phi[i, j + 1]
    ll = phi[i + 1, j]
    lr = phi[i + 1, j + 1]
    case = (ul >= level) * 1 + (ur >= level) * 2 + (lr >= level) * 4 + (ll >= level) * 8
    if case == 0 or case == 15:
        return k
    top_r, top_c = float(i), j + _edge_point(ul, ur, level) if (ul >= level) != (ur >= level) else 0.0
    bot_r, bot_c = i + 1.0, j + _edge_point(ll, lr, level) if (ll >= level) != (lr >= level) else 0.0
    lef_r, lef_c = i + _edge_point(ul, ll, level) if (ul >= level) != (ll >= level) else 0.0, float(j)
    rig_r, rig_c = i + _edge_point(ur, lr, level) if (ur >= level) != (lr >= level) else 0.0, j + 1.0
    if case == 1 or case == 14:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = top_r, top_c, lef_r, lef_c
    elif case == 2 or case == 13:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = top_r, top_c, rig_r, rig_c
    elif case == 3 or case == 12:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = lef_r, lef_c, rig_r, rig_c
    elif case == 4 or case == 11:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = rig_r, rig_c, bot_r, bot_c
    elif case == 6 or case == 9:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = top_r, top_c, bot_r, bot_c
    elif case == 7 or case == 8:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = lef_r, lef_c, bot_r, bot_c
    else:  # saddles 5 and 10: the centre value decides which corners connect
        centre_high = 0.25 * (ul + ur + ll + lr) >= level
        if (case == 5) == centre_high:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = top_r, top_c, rig_r, rig_c
            k += 1
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = lef_r, lef_c, bot_r, bot_c
        else:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = top_r, top_c, lef_r, lef_c
            k += 1
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = rig_r, rig_c, bot_r, bot_c
    return k + 1


@njit(cache=True, nogil=True)
def zero_segments(phi, level):
    """Marching-squares segments (S, 4) of (r0, c0, r1, c1) of the ``level`` set, unassembled.

    Enough for distances and lengths, and several times faster than
    assembling the segments into contours.
    """
    m, n = phi.shape
    count = 0
    for i in range(m - 1):
        for j in range(n - 1):
            a = phi[i, j] >= level
            if a != (phi[i, j + 1] >= level) or a != (phi[i + 1, j] >= level) or a != (phi[i + 1, j + 1] >= level):
                count += 2
    out = np.empty((count, 4))
    k = 0
    for i in range(m - 1):
        for j in range(n - 1):
            k = _cell_segments(phi, i, j, level, out, k)
    return out[:k]
