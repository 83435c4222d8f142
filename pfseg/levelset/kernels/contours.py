"""Zero level sets as segments and closed contours (marching squares), compiled.

Hand-written rather than ``skimage.measure.find_contours``: the particle filter calls it from worker
threads for every particle and step, where a GIL-free compiled loop is needed (scikit-image's holds the
GIL); its crossings are checked against scikit-image's in ``tests/levelset/test_kernels.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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
_SEG_TYPES = np.array(
    [
        [0, 3, 0, 0],  # top-left, cuts off ul
        [0, 1, 0, 1],  # top-right, cuts off ur
        [3, 1, 0, 0],  # left-right, ul above it
        [1, 2, 1, 1],  # right-bottom, cuts off lr
        [0, 2, 0, 0],  # top-bottom, ul left of it
        [3, 2, 1, 0],
    ]
)  # left-bottom, cuts off ll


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
    k = np.int64(0)  # not the literal 0: numba compiled _cell_segments a second time for it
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


# multiplicative hashing of edge ids; the shift keeps the product's well-mixed middle bits (a product that wraps
# past 2**63, on a grid of billions of pixels, is still a slot: the mask keeps it in the table)
_HASH_MULTIPLIER = 2654435761
_HASH_SHIFT = 16


@njit(cache=True, nogil=True)
def _edge_slot(keys, e):
    """The slot of edge id ``e`` in the open-addressing table ``keys`` (size a power of two): its own, or the
    empty one (-1) it would take."""
    mask = keys.shape[0] - 1
    h = ((e * _HASH_MULTIPLIER) >> _HASH_SHIFT) & mask
    while keys[h] != -1 and keys[h] != e:
        h = (h + 1) & mask
    return h


@njit(cache=True, nogil=True)
def _segment_table(phi, level):
    """Every marching-squares segment: its cell, type and two edge ids, and ``partner`` (S, 2): the other
    segment on each of its two edges, or -1 (an edge on the grid's border).

    An edge holds at most two segments, one from each cell beside it.  The
    partners are found with a hash table of the crossed edges, sized by the
    segments: a table indexed by every edge of the grid was 32 bytes a
    pixel, and on a radius-120 object's window its first writes (fresh
    pages) cost more than the contour.
    """
    m, n = phi.shape
    cells = _crossing_cells(phi, level)
    count = cells.shape[0]
    seg_cell = np.empty(2 * count, dtype=np.int64)
    seg_type = np.empty(2 * count, dtype=np.int64)
    seg_edge = np.empty((2 * count, 2), dtype=np.int64)
    # filled by loops, not np.full: each of np.full's signatures compiled for 0.15-0.4 s on a first run
    partner = np.empty((2 * count, 2), dtype=np.int64)
    for q in range(2 * count):
        partner[q, 0] = -1
        partner[q, 1] = -1
    size = 4
    while size < 8 * count:  # at most 4 * count edges: the table stays at most half full
        size *= 2
    keys = np.empty(size, dtype=np.int64)
    for q in range(size):
        keys[q] = -1
    first = np.empty(size, dtype=np.int64)  # the first segment seen on the edge, times 2, plus its end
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
                h = _edge_slot(keys, e)
                if keys[h] == -1:
                    keys[h] = e
                    first[h] = 2 * S + k
                else:
                    other = first[h] // 2
                    partner[S, k] = other
                    partner[other, first[h] % 2] = S
            S += 1
    return seg_cell[:S], seg_type[:S], seg_edge[:S], partner[:S]


@njit(cache=True, nogil=True)
def _chain_start(s0, partner, seg_edge):
    """Where the chain through segment ``s0`` starts: (segment, its entry end, closed)."""
    # walk back through end 0 to the free end of an open chain, or round to s0
    s = s0
    k_out = 0
    while True:
        nxt = partner[s, k_out]
        if nxt == -1:
            return s, k_out, False
        if nxt == s0:
            return s0, 0, True
        k_out = 1 if seg_edge[nxt, 0] == seg_edge[s, k_out] else 0
        s = nxt


@njit(cache=True, nogil=True)
def _reverse(points, lo, hi):
    while lo < hi:
        for d in range(2):
            tmp = points[lo, d]
            points[lo, d] = points[hi, d]
            points[hi, d] = tmp
        lo += 1
        hi -= 1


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
    n = phi.shape[1]
    seg_cell, seg_type, seg_edge, partner = _segment_table(phi, level)
    S = seg_cell.shape[0]
    visited = np.zeros(S, dtype=np.bool_)
    points = np.empty((2 * S, 2))
    starts = np.empty(S + 1, dtype=np.int64)
    closed = np.empty(S, dtype=np.bool_)
    P = np.int64(0)  # not the literal 0: numba compiled _reverse a second time for it
    C = 0
    for s0 in range(S):
        if visited[s0]:
            continue
        s, k_in, is_closed = _chain_start(s0, partner, seg_edge)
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
            nxt = partner[s, 1 - k_in]
            if nxt == -1 or visited[nxt]:
                break
            k_in = 0 if seg_edge[nxt, 0] == e else 1
            s = nxt
        if best_cross < 0.0:
            _reverse(points, begin, P - 1)
        starts[C] = begin
        closed[C] = is_closed
        C += 1
    starts[C] = P
    return points[:P], starts[: C + 1], closed[:C]


@njit(cache=True, nogil=True)
def _longest_first(lengths):
    """(C,) int64: the indices of ``lengths`` longest first, ties in their order (a stable insertion sort:
    a contour has a few components)."""
    order = np.arange(lengths.shape[0])
    for i in range(1, lengths.shape[0]):
        k = order[i]
        j = i - 1
        while j >= 0 and lengths[order[j]] < lengths[k]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = k
    return order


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
    # loops, not a slice assignment and np.argsort(kind="mergesort"): those two compiled numba's broadcasting
    # checks, their error strings and its merge sort, about half of this kernel's compile time
    m, n = phi.shape
    padded = np.empty((m + 2, n + 2))
    for i in range(m + 2):
        for j in range(n + 2):
            padded[i, j] = phi[i - 1, j - 1] if 0 < i <= m and 0 < j <= n else pad
    points, starts, _ = zero_contours(padded, 0.0)
    C = starts.shape[0] - 1
    lengths = np.zeros(C)
    for c in range(C):
        for p in range(starts[c], starts[c + 1] - 1):
            lengths[c] += math.hypot(points[p + 1, 0] - points[p, 0], points[p + 1, 1] - points[p, 1])
    order = _longest_first(lengths)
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
