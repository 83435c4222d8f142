"""Connected components of a level set's signs (union-find over row runs), compiled: isolated pixels,
specks below an area, components outside a support.

Hand-written rather than ``scipy.ndimage.label``: called per particle from worker threads without the
GIL; checked against ``scipy.ndimage.label`` in the tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
        if (
            (phi[i - 1, j] < 0.0) != neg
            and (phi[i + 1, j] < 0.0) != neg
            and (phi[i, j - 1] < 0.0) != neg
            and (phi[i, j + 1] < 0.0) != neg
        ):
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
