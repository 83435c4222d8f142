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
from numba import njit, prange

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


@njit(cache=True, nogil=True, fastmath=True)
def band_distance(segments, shape_r, shape_c, width):
    """Unsigned distance to line segments, exact within ``width``, ``width`` beyond.

    ``segments`` is (S, 4) rows of (r0, c0, r1, c1).  Each segment only visits
    the pixels of its bounding box grown by ``width``, so the cost scales
    with contour length times band area, not with the image area.  The
    inner loop keeps only a running minimum of squared distances, without
    branches, so it vectorises (2x faster than tracking which segment is
    nearest, as :func:`band_distance_values` must).
    """
    d2 = np.full((shape_r, shape_c), width * width)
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
    return np.sqrt(d2)


@njit(cache=True, nogil=True, inline="always")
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
    grad = math.sqrt(g2)
    g2e = g2 + 1e-10
    # g2e * sqrt(g2e) rather than g2e ** 1.5: a libm pow call per pixel cost half the step
    kappa = (prr * pc * pc - 2.0 * pr * pc * prc + pcc * pr * pr) / (g2e * math.sqrt(g2e))
    return min(1.0, max(-1.0, kappa)), pr, pc, grad


@njit(cache=True, nogil=True)
def band_speed(phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm,
               w_region, w_edge, mu, balloon, anchor, anchor_weight, hold):
    """Level-set velocity ``d phi / dt`` at the band pixels ``(rows[k], cols[k])``.

    ``phi_t = |grad phi| (w_region F + mu kappa + w_edge g (kappa - balloon))
    + w_edge grad g . grad phi - anchor_weight (phi - anchor)`` with the
    normalised region force ``F = clip((rho(Y - c_in) - rho(Y - c_out)) / norm, -1, 1)``:
    gradient descent on the Chan-Vese + length + geodesic energy for a level
    set that is negative inside, plus the pull ``d^2(C, C_hat) / Delta_r``
    towards an anchor level set (the sampled contour of mode tracking).
    Where ``hold`` (uint8, the shape of ``phi``; any other shape: nowhere)
    is non-zero only the pull acts: pixels without evidence (an occluder)
    leave the contour to its prior.
    """
    out = np.empty(rows.shape[0])
    held = hold.shape[0] == phi.shape[0] and hold.shape[1] == phi.shape[1]
    for k in range(rows.shape[0]):
        i = rows[k]
        j = cols[k]
        if held and hold[i, j]:
            out[k] = -anchor_weight * (phi[i, j] - anchor[i, j]) if anchor_weight > 0.0 else 0.0
            continue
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
               w_region, w_edge, mu, balloon, anchor, anchor_weight, hold, dt, clamp, n_steps):
    """``n_steps`` explicit steps of :func:`band_speed` + :func:`apply_update` on one band, in place.

    One call instead of 2 * n_steps from Python: no interpreter work and no
    GIL between steps, so particles evolved in threads run side by side.
    The region force of a band pixel depends on its intensity and the
    means only, so it is computed once for all steps (the same arithmetic,
    the same result as :func:`band_speed` step by step, tested bitwise).
    The per-pixel speed is written out here rather than shared with
    :func:`band_speed` through a helper: with one, the whole evolution
    measured 2.2x slower (2.3 -> 5.1 ms per particle; numba's inlining
    loses the hoisted branches).
    """
    B = rows.shape[0]
    region = np.zeros(B)
    if w_region > 0.0:
        for k in range(B):
            y = image[rows[k], cols[k]]
            f = (rho(y - c_in, potential, scale) - rho(y - c_out, potential, scale)) / norm
            region[k] = w_region * min(1.0, max(-1.0, f))
    speed = np.empty(B)
    found = np.empty(B, dtype=np.int64)
    values = np.empty(B)
    held = hold.shape[0] == phi.shape[0] and hold.shape[1] == phi.shape[1]
    for _ in range(n_steps):
        for k in range(B):
            i = rows[k]
            j = cols[k]
            if held and hold[i, j]:
                speed[k] = -anchor_weight * (phi[i, j] - anchor[i, j]) if anchor_weight > 0.0 else 0.0
                continue
            kappa, pr, pc, grad = curvature_at(phi, i, j)
            force = mu * kappa
            if w_region > 0.0:
                force += region[k]
            advect = 0.0
            if w_edge > 0.0:
                force += w_edge * g[i, j] * (kappa - balloon)
                advect = w_edge * (g_r[i, j] * pr + g_c[i, j] * pc)
            speed[k] = force * grad + advect
            if anchor_weight > 0.0:
                speed[k] -= anchor_weight * (phi[i, j] - anchor[i, j])
        apply_update(phi, rows, cols, speed, dt, clamp)
        _fill_isolated(phi, rows, cols, found, values)


@njit(cache=True, nogil=True)
def fill_isolated(phi, rows, cols):
    """Give band pixels whose sign no 4-neighbour shares the mean of their neighbours (in place).

    Noise flips single pixels of a band evolution; the clipped curvature
    cannot undo a one-pixel island, which then multiplies the contour's
    segments (and the cost of every reinitialisation) until the specks are
    dropped at the end.  Returns the number of pixels changed.
    """
    return _fill_isolated(phi, rows, cols, np.empty(rows.shape[0], dtype=np.int64), np.empty(rows.shape[0]))


@njit(cache=True, nogil=True)
def _fill_isolated(phi, rows, cols, found, values):
    """:func:`fill_isolated` with its work arrays (at least as long as the band) given."""
    m, n = phi.shape
    count = 0
    for k in range(rows.shape[0]):
        i = rows[k]
        j = cols[k]
        if i == 0 or j == 0 or i == m - 1 or j == n - 1:
            continue
        neg = phi[i, j] < 0.0
        if ((phi[i - 1, j] < 0.0) != neg and (phi[i + 1, j] < 0.0) != neg
                and (phi[i, j - 1] < 0.0) != neg and (phi[i, j + 1] < 0.0) != neg):
            found[count] = k
            count += 1
    # all means first, then all writes: the result does not depend on the band's order
    for q in range(count):
        i = rows[found[q]]
        j = cols[found[q]]
        values[q] = 0.25 * (phi[i - 1, j] + phi[i + 1, j] + phi[i, j - 1] + phi[i, j + 1])
    for q in range(count):
        phi[rows[found[q]], cols[found[q]]] = values[q]
    return count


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
    displacement) to the band around it, by closest point.  Squared
    distances are compared and one square root taken per pixel at the end
    (the same minimum: the root is monotonic and correctly rounded).
    """
    dist = np.full((shape_r, shape_c), width * width)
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
    return np.sqrt(dist), val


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
def _edge_point(a, b, level):
    return (level - a) / (b - a)


@njit(cache=True, nogil=True)
def _crosses(phi, i, j, level):
    a = phi[i, j] >= level
    return a != (phi[i, j + 1] >= level) or a != (phi[i + 1, j] >= level) or a != (phi[i + 1, j + 1] >= level)


# Edges of cell (i, j): 0 top, 1 right, 2 bottom, 3 left.  The segment types of a cell as
# (edge, edge, reference corner row offset, column offset): the corner lies strictly on one
# side of the segment and tells which side is inside.
_SEG_TYPES = np.array([[0, 3, 0, 0],   # top-left, cuts off ul
                       [0, 1, 0, 1],   # top-right, cuts off ur
                       [3, 1, 0, 0],   # left-right, ul above it
                       [1, 2, 1, 1],   # right-bottom, cuts off lr
                       [0, 2, 0, 0],   # top-bottom, ul left of it
                       [3, 2, 1, 0]])  # left-bottom, cuts off ll


@njit(cache=True, nogil=True)
def _cell_types(case, centre_high):
    """The one or two segment types (indices into _SEG_TYPES, -1 for none) of a marching-squares case."""
    if case == 1 or case == 14:
        return 0, -1
    if case == 2 or case == 13:
        return 1, -1
    if case == 3 or case == 12:
        return 2, -1
    if case == 4 or case == 11:
        return 3, -1
    if case == 6 or case == 9:
        return 4, -1
    if case == 7 or case == 8:
        return 5, -1
    if (case == 5) == centre_high:
        return 1, 5
    return 0, 3


@njit(cache=True, nogil=True)
def _edge_crossing(phi, i, j, e, level):
    """(row, column) where the level crosses edge ``e`` of cell (i, j), by linear interpolation along it."""
    if e == 0:
        return float(i), j + _edge_point(phi[i, j], phi[i, j + 1], level)
    if e == 1:
        return i + _edge_point(phi[i, j + 1], phi[i + 1, j + 1], level), j + 1.0
    if e == 2:
        return i + 1.0, j + _edge_point(phi[i + 1, j], phi[i + 1, j + 1], level)
    return i + _edge_point(phi[i, j], phi[i + 1, j], level), float(j)


@njit(cache=True, nogil=True)
def _cell_case(phi, i, j, level):
    """Marching-squares case of cell (i, j) (corner bits ul 1, ur 2, lr 4, ll 8 set where >= level)
    and whether its centre (the mean of the corners) is >= level, which decides saddles."""
    ul = phi[i, j]
    ur = phi[i, j + 1]
    ll = phi[i + 1, j]
    lr = phi[i + 1, j + 1]
    case = (ul >= level) * 1 + (ur >= level) * 2 + (lr >= level) * 4 + (ll >= level) * 8
    return case, 0.25 * (ul + ur + ll + lr) >= level


@njit(cache=True, nogil=True)
def _cell_segments(phi, i, j, level, out, k):
    """Write the marching-squares segments of cell (i, j) into out[k:], return the new k."""
    case, centre_high = _cell_case(phi, i, j, level)
    t1, t2 = _cell_types(case, centre_high)
    for t in (t1, t2):
        if t < 0:
            continue
        out[k, 0], out[k, 1] = _edge_crossing(phi, i, j, _SEG_TYPES[t, 0], level)
        out[k, 2], out[k, 3] = _edge_crossing(phi, i, j, _SEG_TYPES[t, 1], level)
        k += 1
    return k


@njit(cache=True, nogil=True)
def _crossing_cells(phi, level):
    """Flat indices ``i * N + j`` of the cells (i, j) the ``level`` set crosses, in raster order."""
    m, n = phi.shape
    cells = np.empty(max(m - 1, 0) * max(n - 1, 0), dtype=np.int64)
    count = 0
    for i in range(m - 1):
        for j in range(n - 1):
            if _crosses(phi, i, j, level):
                cells[count] = i * n + j
                count += 1
    return cells[:count]


@njit(cache=True, nogil=True)
def zero_segments(phi, level):
    """Marching-squares segments (S, 4) of (r0, c0, r1, c1) of the ``level`` set, unassembled.

    Enough for distances and lengths, and several times faster than
    assembling the segments into contours.  The grid is scanned once to
    list the cells the level crosses; only those are cut into segments.
    """
    m, n = phi.shape
    cells = _crossing_cells(phi, level)
    count = cells.shape[0]
    out = np.empty((2 * count, 4))
    k = 0
    for c in range(count):
        k = _cell_segments(phi, cells[c] // n, cells[c] % n, level, out, k)
    return out[:k]


@njit(cache=True, nogil=True)
def _edge_id(i, j, e, m, n):
    """A number for each grid edge, the same from both cells that share it."""
    if e == 0:
        return i * (n - 1) + j
    if e == 2:
        return (i + 1) * (n - 1) + j
    if e == 3:
        return m * (n - 1) + i * n + j
    return m * (n - 1) + i * n + j + 1


@njit(cache=True, nogil=True)
def _other(slot0, slot1, edge, seg):
    return slot1[edge] if slot0[edge] == seg else slot0[edge]


@njit(cache=True, nogil=True)
def zero_contours(phi, level):
    """Marching-squares segments of the ``level`` set chained into polylines.

    Returns ``points`` (P, 2) of row/column vertices of all polylines
    concatenated, ``starts`` (C + 1,) the offset of each, and ``closed`` (C,).
    Closed polylines repeat their first vertex at the end; open ones end on
    the grid border.  Every polyline is oriented with the region below
    ``level`` on its left (in row/column coordinates), like scikit-image's
    ``find_contours`` with its defaults; saddles pair corners as
    :func:`zero_segments` does.
    """
    m, n = phi.shape
    cells = _crossing_cells(phi, level)
    count = cells.shape[0]
    seg_cell = np.empty(2 * count, dtype=np.int64)
    seg_type = np.empty(2 * count, dtype=np.int64)
    seg_edge = np.empty((2 * count, 2), dtype=np.int64)
    n_edges = m * (n - 1) + (m - 1) * n
    slot0 = np.full(n_edges, -1, dtype=np.int64)
    slot1 = np.full(n_edges, -1, dtype=np.int64)
    S = 0
    for c in range(count):
        i = cells[c] // n
        j = cells[c] % n
        t1, t2 = _cell_types(*_cell_case(phi, i, j, level))
        for t in (t1, t2):
            if t < 0:
                continue
            seg_cell[S] = cells[c]
            seg_type[S] = t
            for k in range(2):
                e = _edge_id(i, j, _SEG_TYPES[t, k], m, n)
                seg_edge[S, k] = e
                if slot0[e] == -1:
                    slot0[e] = S
                else:
                    slot1[e] = S
            S += 1
    visited = np.zeros(S, dtype=np.bool_)
    points = np.empty((2 * S, 2))
    starts = np.empty(S + 1, dtype=np.int64)
    closed = np.empty(S, dtype=np.bool_)
    P = 0
    C = 0
    for s0 in range(S):
        if visited[s0]:
            continue
        # walk back through end 0 to the free end of an open chain, or round to s0
        s = s0
        k_out = 0
        is_closed = False
        while True:
            nxt = _other(slot0, slot1, seg_edge[s, k_out], s)
            if nxt == -1:
                break
            if nxt == s0:
                is_closed = True
                break
            k_out = 1 if seg_edge[nxt, 0] == seg_edge[s, k_out] else 0
            s = nxt
        if is_closed:
            s, k_in = s0, 0
        else:
            s, k_in = s, k_out
        begin = P
        best_len = -1.0
        best_cross = 0.0
        while True:
            visited[s] = True
            i = seg_cell[s] // n
            j = seg_cell[s] % n
            t = seg_type[s]
            ar, ac = _edge_crossing(phi, i, j, _SEG_TYPES[t, k_in], level)
            br, bc = _edge_crossing(phi, i, j, _SEG_TYPES[t, 1 - k_in], level)
            if P == begin:
                points[P, 0] = ar
                points[P, 1] = ac
                P += 1
            points[P, 0] = br
            points[P, 1] = bc
            P += 1
            seg_len = (br - ar) ** 2 + (bc - ac) ** 2
            if seg_len > best_len:
                xr = i + _SEG_TYPES[t, 2]
                xc = j + _SEG_TYPES[t, 3]
                cross = (br - ar) * (xc - ac) - (bc - ac) * (xr - ar)
                # positive when the region below the level lies on the left
                best_cross = cross if phi[xr, xc] < level else -cross
                best_len = seg_len
            e = seg_edge[s, 1 - k_in]
            nxt = _other(slot0, slot1, e, s)
            if nxt == -1 or visited[nxt]:
                break
            k_in = 0 if seg_edge[nxt, 0] == e else 1
            s = nxt
        if best_cross < 0.0:
            lo = begin
            hi = P - 1
            while lo < hi:
                for d in range(2):
                    tmp = points[lo, d]
                    points[lo, d] = points[hi, d]
                    points[hi, d] = tmp
                lo += 1
                hi -= 1
        starts[C] = begin
        closed[C] = is_closed
        C += 1
    starts[C] = P
    return points[:P], starts[:C + 1], closed[:C]


@njit(cache=True, nogil=True)
def signed_distance(phi, width):
    """Signed distance to the zero level of ``phi`` (marching squares on ``phi``), exact within ``width``.

    The sign is ``phi``'s own, so the zero level stays where it was; beyond
    ``width`` the result is clamped to +-width.
    """
    m, n = phi.shape
    segments = zero_segments(phi, 0.0)
    if segments.shape[0] == 0:
        out = np.full((m, n), width)
    else:
        out = band_distance(segments, m, n, width)
    for i in range(m):
        for j in range(n):
            if phi[i, j] < 0.0:
                out[i, j] = -out[i, j]
    return out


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
def flip_specks(phi, min_area):
    """Move the pixels of :func:`speck_pixels` just across the zero level (in place); returns their number."""
    flip, count = speck_pixels(phi, min_area)
    if count:
        m, n = phi.shape
        for i in range(m):
            for j in range(n):
                if flip[i, j]:
                    phi[i, j] = 0.5 if phi[i, j] < 0.0 else -0.5
    return count


@njit(cache=True, nogil=True)
def evolve_fixed(phi, image, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon,
                 anchor, anchor_weight, hold, dt, band_width, reach, iterations, reinit_every, speck_area):
    """A whole narrow-band evolution with fixed region means, in one call (no GIL, no interpreter).

    ``reinit_every`` steps of :func:`band_steps` on the band |phi| < band_width,
    then :func:`signed_distance` and a new band, until ``iterations`` steps
    are done; components and holes below ``speck_area`` pixels are dropped
    (:func:`flip_specks`) before the last reinitialisation.  ``phi`` must be
    a signed distance out to ``reach`` already; it is not modified (a new
    array is returned, a signed distance out to ``reach``).
    """
    phi = phi.copy()
    # between steps the band and its neighbours (up to a diagonal step beyond) need exact distances, no more:
    # the same evolution as reinitialising out to reach, on a smaller box per segment
    inner = min(reach, band_width + 1.5)
    done = 0
    while done < iterations:
        rows, cols = band_of(phi, band_width)
        if rows.shape[0] == 0:
            break
        steps = min(reinit_every, iterations - done)
        band_steps(phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm, w_region, w_edge,
                   mu, balloon, anchor, anchor_weight, hold, dt, reach, steps)
        done += steps
        if done < iterations:
            phi = signed_distance(phi, inner)
    specks = flip_specks(phi, speck_area) if speck_area > 0.0 else 0
    if done == 0 and specks == 0:
        return phi
    return signed_distance(phi, reach)


# --- per-particle work of the particle filter, free of the GIL -----------------------------


@njit(cache=True, nogil=True)
def arclength_segments(phi, pad):
    """Zero-level segments of ``phi`` padded by ``pad``, and the arclength parameter of their ends.

    Components are closed (``phi`` is padded with the positive value
    ``pad``), ordered longest first, each starting at its top-most
    (then left-most) vertex; the parameter runs over their concatenated
    length, normalised to [0, 1).  Components of fewer than 3 vertices
    are left out.

    Returns
    -------
    segments : (S, 4) ndarray of (r0, c0, r1, c1), in ``phi``'s coordinates
    params : (S, 2) ndarray, parameter of each segment's two ends
    """
    m, n = phi.shape
    padded = np.full((m + 2, n + 2), pad)
    padded[1:m + 1, 1:n + 1] = phi
    points, starts, _ = zero_contours(padded, 0.0)
    C = starts.shape[0] - 1
    lengths = np.zeros(C)
    for c in range(C):
        for p in range(starts[c], starts[c + 1] - 1):
            lengths[c] += math.hypot(points[p + 1, 0] - points[p, 0], points[p + 1, 1] - points[p, 1])
    order = np.argsort(-lengths, kind="mergesort")  # stable: ties keep raster order
    segments = np.empty((points.shape[0], 4))
    params = np.empty((points.shape[0], 2))
    S = 0
    total = 0.0
    for oc in range(C):
        c = order[oc]
        a, b = starts[c], starts[c + 1]
        if b - a < 3:
            continue
        if abs(points[a, 0] - points[b - 1, 0]) < 1e-8 and abs(points[a, 1] - points[b - 1, 1]) < 1e-8:
            b -= 1  # the closing vertex repeats the first
        top = a
        for p in range(a + 1, b):
            if points[p, 0] < points[top, 0] or (points[p, 0] == points[top, 0] and points[p, 1] < points[top, 1]):
                top = p
        count = b - a
        for k in range(count):
            p = a + (top - a + k) % count
            q = a + (top - a + k + 1) % count
            segments[S, 0] = points[p, 0] - 1.0
            segments[S, 1] = points[p, 1] - 1.0
            segments[S, 2] = points[q, 0] - 1.0
            segments[S, 3] = points[q, 1] - 1.0
            step = math.hypot(points[q, 0] - points[p, 0], points[q, 1] - points[p, 1])
            params[S, 0] = total
            total += step
            params[S, 1] = total
            S += 1
    total = max(total, 1e-12)
    for s in range(S):
        params[s, 0] /= total
        params[s, 1] /= total
    return segments[:S], params[:S]


@njit(cache=True, nogil=True, inline="always")
def _spline_at(s, y, second):
    K = y.shape[0]
    h = 1.0 / K
    x = (s % 1.0) * K
    k = min(int(math.floor(x)), K - 1)
    t = x - k
    k1 = (k + 1) % K
    u = 1.0 - t
    return u * y[k] + t * y[k1] + h * h / 6.0 * ((u * u * u - u) * second[k] + (t * t * t - t) * second[k1])


@njit(cache=True, nogil=True, inline="always")
def _trigonometric_at(s, freq, a, b):
    out = 0.0
    for m in range(freq.shape[0]):
        angle = 2.0 * math.pi * freq[m] * s
        out += a[m] * math.cos(angle) + b[m] * math.sin(angle)
    return out


@njit(cache=True, nogil=True)
def periodic_spline_values(s, y, second):
    """Periodic cubic spline through ``y[k]`` at ``k / K``, with second derivatives ``second``, at ``s``."""
    out = np.empty(s.shape[0])
    for p in range(s.shape[0]):
        out[p] = _spline_at(s[p], y, second)
    return out


@njit(cache=True, nogil=True)
def trigonometric_values(s, freq, a, b):
    """``sum_m a[m] cos(2 pi freq[m] s) + b[m] sin(2 pi freq[m] s)`` at each ``s``."""
    out = np.empty(s.shape[0])
    for p in range(s.shape[0]):
        out[p] = _trigonometric_at(s[p], freq, a, b)
    return out


@njit(cache=True, nogil=True)
def interpolant_values(s, spline, y, second, freq, a, b):
    """:func:`periodic_spline_values` when ``spline``, else :func:`trigonometric_values`."""
    if spline:
        return periodic_spline_values(s, y, second)
    return trigonometric_values(s, freq, a, b)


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
    moved = phi
    if deform:
        ends = interpolant_values(params.ravel(), spline, y, second, freq, a, b).reshape((-1, 2))
        moved = moved_level_set(phi, segments, ends, reach)
    if t_r != 0.0 or t_c != 0.0:
        moved = warp_affine(moved, 1.0, 0.0, 0.0, 1.0, -t_r, -t_c, reach, m, n)
    return signed_distance(moved, reach)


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
    dist, disp = band_distance_values(segments, values, phi.shape[0], phi.shape[1], width)
    m, n = phi.shape
    for i in range(m):
        for j in range(n):
            d = -dist[i, j] if phi[i, j] < 0.0 else dist[i, j]
            dist[i, j] = d - disp[i, j]
    return dist


@njit(cache=True, nogil=True, inline="always")
def _find(parent, p):
    while parent[p] != p:
        parent[p] = parent[parent[p]]  # path halving
        p = parent[p]
    return p


@njit(cache=True, nogil=True)
def _sign_runs(phi):
    """Runs of equal sign (``phi < 0`` or not) along each row: (row, first column, end column, negative)."""
    m, n = phi.shape
    count = 0
    for i in range(m):
        count += 1
        for j in range(1, n):
            count += (phi[i, j] < 0.0) != (phi[i, j - 1] < 0.0)
    runs = np.empty((count, 4), dtype=np.int64)
    k = 0
    for i in range(m):
        start = 0
        for j in range(1, n + 1):
            if j == n or (phi[i, j] < 0.0) != (phi[i, j - 1] < 0.0):
                runs[k, 0] = i
                runs[k, 1] = start
                runs[k, 2] = j
                runs[k, 3] = phi[i, start] < 0.0
                k += 1
                start = j
    return runs


@njit(cache=True, nogil=True)
def _run_components(runs):
    """Union-find roots of the runs: same sign and overlapping columns in adjacent rows (4-connected)."""
    R = runs.shape[0]
    parent = np.arange(R)
    prev = 0  # first run of the previous row
    k = 0
    while k < R:
        row = runs[k, 0]
        end = k
        while end < R and runs[end, 0] == row:
            end += 1
        if k > 0 and runs[prev, 0] == row - 1:
            p = prev
            for q in range(k, end):
                while p < k and runs[p, 2] <= runs[q, 1]:
                    p += 1
                r = p
                while r < k and runs[r, 1] < runs[q, 2]:
                    if runs[r, 3] == runs[q, 3]:
                        a = _find(parent, r)
                        b = _find(parent, q)
                        if a != b:
                            parent[max(a, b)] = min(a, b)
                    r += 1
        prev = k
        k = end
    for r in range(R):
        parent[r] = _find(parent, r)
    return parent


@njit(cache=True, nogil=True)
def speck_pixels(phi, min_area):
    """Pixels of the inside components and holes smaller than ``min_area`` (4-connected).

    A side (inside or outside) that is one component keeps it whatever
    its size.  Components are built from runs of equal sign along the rows
    (a handful per row), so the cost is one scan of the grid.  Returns a
    boolean mask and the number of pixels in it.
    """
    m, n = phi.shape
    runs = _sign_runs(phi)
    root = _run_components(runs)
    R = runs.shape[0]
    sizes = np.zeros(R, dtype=np.int64)
    components = np.zeros(2, dtype=np.int64)  # per side: outside, inside
    for r in range(R):
        sizes[root[r]] += runs[r, 2] - runs[r, 1]
        if root[r] == r:
            components[runs[r, 3]] += 1
    flip = np.zeros((m, n), dtype=np.bool_)
    total = 0
    for r in range(R):
        if sizes[root[r]] < min_area and components[runs[r, 3]] > 1:
            for j in range(runs[r, 1], runs[r, 2]):
                flip[runs[r, 0], j] = True
            total += runs[r, 2] - runs[r, 1]
    return flip, total


@njit(cache=True, nogil=True)
def unsupported_components(phi, support):
    """Pixels of the inside components of ``phi`` that lie mostly (over half their area) outside ``support``.

    ``support`` is a level set on the same grid (negative inside), the region
    a component must come from: an island that grew beside the contour
    during mode tracking is not there, while both halves of a region that
    split are.  The component with the most support is kept whatever its
    share.  4-connected components from row runs, as :func:`speck_pixels`.
    Returns a boolean mask and its pixel count.
    """
    m, n = phi.shape
    runs = _sign_runs(phi)
    root = _run_components(runs)
    R = runs.shape[0]
    sizes = np.zeros(R, dtype=np.int64)
    inside = np.zeros(R, dtype=np.int64)
    for r in range(R):
        if runs[r, 3]:
            i = runs[r, 0]
            sizes[root[r]] += runs[r, 2] - runs[r, 1]
            for j in range(runs[r, 1], runs[r, 2]):
                inside[root[r]] += support[i, j] < 0.0
    best = -1  # the component with the most support is always kept: the contour itself, however far it moved
    for r in range(R):
        if runs[r, 3] and root[r] == r and (best < 0 or inside[r] > inside[best]):
            best = r
    drop = np.zeros((m, n), dtype=np.bool_)
    total = 0
    for r in range(R):
        if runs[r, 3] and root[r] != best and 2 * inside[root[r]] < sizes[root[r]]:
            for j in range(runs[r, 1], runs[r, 2]):
                drop[runs[r, 0], j] = True
            total += runs[r, 2] - runs[r, 1]
    return drop, total


@njit(cache=True, nogil=True)
def region_moments(phi):
    """Pixel count, sums of rows and columns, and of their products over ``phi < 0``: (n, sr, sc, srr, src, scc)."""
    m, n = phi.shape
    count = 0.0
    sr = sc = srr = src = scc = 0.0
    for i in range(m):
        for j in range(n):
            if phi[i, j] < 0.0:
                count += 1.0
                sr += i
                sc += j
                srr += i * i
                src += i * j
                scc += j * j
    return count, sr, sc, srr, src, scc


@njit(cache=True, nogil=True)
def sign_differences(a, b):
    """Number of pixels where exactly one of ``a``, ``b`` is negative: the area of the symmetric difference."""
    m, n = a.shape
    count = 0
    for i in range(m):
        for j in range(n):
            count += (a[i, j] < 0.0) != (b[i, j] < 0.0)
    return count


@njit(cache=True, nogil=True)
def seen_sign_differences(a, b, hold):
    """:func:`sign_differences` counted only where ``hold`` (uint8) is 0: the seen part of the symmetric difference."""
    m, n = a.shape
    count = 0
    for i in range(m):
        for j in range(n):
            if hold[i, j] == 0:
                count += (a[i, j] < 0.0) != (b[i, j] < 0.0)
    return count


@njit(cache=True, nogil=True)
def length_and_edge(phi, g, with_edge):
    """Length of the zero level of ``phi`` and, when ``with_edge``, the integral of ``g`` along it.

    ``g`` is sampled bilinearly at each segment's midpoint (nearest border
    value outside the grid).
    """
    segments = zero_segments(phi, 0.0)
    length = 0.0
    edge = 0.0
    for s in range(segments.shape[0]):
        ar, ac, br, bc = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
        seg = math.hypot(br - ar, bc - ac)
        length += seg
        if with_edge:
            edge += _bilinear(g, 0.5 * (ar + br), 0.5 * (ac + bc)) * seg
    return length, edge


@njit(cache=True, nogil=True)
def region_box(phi):
    """Bounding box (r0, r1, c0, c1), ends exclusive, of ``phi < 0``; (0, 0, 0, 0) when the region is empty."""
    m, n = phi.shape
    r0, r1, c0, c1 = m, -1, n, -1
    for i in range(m):
        for j in range(n):
            if phi[i, j] < 0.0:
                r0 = min(r0, i)
                r1 = max(r1, i)
                c0 = min(c0, j)
                c1 = max(c1, j)
    if r1 < 0:
        return 0, 0, 0, 0
    return r0, r1 + 1, c0, c1 + 1


@njit(cache=True, nogil=True)
def weighted_mean_probability(stack, W):
    """Weighted mean of the level sets ``stack`` (P, M, N), the weight of ``stack < 0`` per pixel, and each region's area."""
    P, m, n = stack.shape
    mean = np.zeros((m, n))
    prob = np.zeros((m, n))
    areas = np.zeros(P, dtype=np.int64)
    for p in range(P):
        w = W[p]
        for i in range(m):
            for j in range(n):
                v = stack[p, i, j]
                mean[i, j] += w * v
                if v < 0.0:
                    prob[i, j] += w
                    areas[p] += 1
    return mean, prob, areas



@njit(cache=True, nogil=True, inline="always")
def _bilinear(img, r, c):
    """``img`` at (r, c), bilinear, the nearest border value outside the grid."""
    m, n = img.shape
    r = min(max(r, 0.0), m - 1.0)
    c = min(max(c, 0.0), n - 1.0)
    r0 = min(int(r), m - 2) if m > 1 else 0
    c0 = min(int(c), n - 2) if n > 1 else 0
    r1 = min(r0 + 1, m - 1)
    c1 = min(c0 + 1, n - 1)
    fr = r - r0
    fc = c - c0
    return ((1 - fr) * (1 - fc) * img[r0, c0] + (1 - fr) * fc * img[r0, c1]
            + fr * (1 - fc) * img[r1, c0] + fr * fc * img[r1, c1])


@njit(cache=True, parallel=True)
def predicted_residuals(points, normals, s, ds, following, offsets, centres, kind, translations, y, second,
                        freq, a, b, linear, dist, origin_r, origin_c, areas):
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
