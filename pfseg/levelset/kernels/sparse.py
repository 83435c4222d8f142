"""Sparse-field evolution (Whitaker 1998), compiled: the zero layer and two layers on each side kept as
lists, the speed evaluated on the zero layer only, one exact reinitialisation at the end.

A narrow band of half width ``w`` evaluates the speed on about ``2 w`` pixels per pixel of outline and
rebuilds exact distances every few steps; the sparse field evaluates it on about one, and keeps the
layers' values by unit steps from the zero layer (a city-block distance, enough for the curvature's
differences).  Labels: 0 the zero layer (values in [-0.5, 0.5]), -1/-2 and +1/+2 the layers inside and
outside, -3/+3 beyond (values left as they are, only their sign is read).

The work is done on a copy of the level set with a one-pixel frame (label ``BORDER``, never a layer):
a point's neighbours are then its linear index +-1 and +-(columns + 2), without bounds checks or
divisions, which measured 1.6x faster per step than checking the bounds.  Every list is compacted once
per step, so a step costs O(outline).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .band import speed_at
from .components import flip_specks
from .distance import signed_distance

# a step moves the zero layer's values by at most this much, so the interface crosses at most one pixel
MAX_CHANGE = 0.5
FAR = 3
BORDER = 9  # the frame around the grid: matches no layer and no FAR
# the layer lists start with room for this many times the window's rows + columns per layer
START_CAPACITY = 4


@njit(cache=True, nogil=True, inline="always")
def _push(lists, counts, row, p):
    """Append ``p`` to row ``row`` of ``lists``, doubling the rows' capacity when full; the (new) lists."""
    if counts[row] == lists.shape[1]:
        lists = _grown(lists)
    lists[row, counts[row]] = p
    counts[row] += 1
    return lists


@njit(cache=True, nogil=True)
def _grown(lists):
    """``lists`` (R, C) copied into (R, 2 C), the new half left unset.

    Loops, not a slice assignment: inlined at each of the ten ``_push``
    sites, numba's broadcasting checks compiled again at every one (the
    sparse evolution compiled for 20.9 s on an empty cache, measured).
    """
    rows, cols = lists.shape
    grown = np.empty((rows, 2 * cols), dtype=lists.dtype)
    for r in range(rows):
        for c in range(cols):
            grown[r, c] = lists[r, c]
    return grown


@njit(cache=True, nogil=True)
def sparse_layers(phi):
    """The framed working copy of a signed distance ``phi`` (M, N), its labels and its layer lists.

    The zero layer is every pixel with |phi| <= 0.5: for a signed distance
    (1-Lipschitz) one of any two 4-neighbours of opposite signs is in it.
    For a level set that is not one (steeper somewhere), the pixel nearer
    zero of any opposite-sign pair without one joins it, its value clipped
    to +-0.5 (in raster order), so no stretch of the outline is left out.
    Layers +-1 and +-2 are the pixels next to the layer before, with the
    unit-step values of :func:`_from_inner`.  Returns ``(work, label,
    lists, counts)``: ``work`` and ``label`` ((M + 2) * (N + 2),) float64
    and int8, flat over the framed grid; ``lists`` (5, capacity) int64 of
    which row ``L + 2`` holds the ``counts[L + 2]`` points of layer ``L``.
    The capacity starts at a few times the window's side and doubles when
    needed: lists of the window's size cost more to allocate (0.2 ms a
    particle, measured) than the whole layer set-up.
    """
    m, n = phi.shape
    w = n + 2
    work = np.zeros((m + 2) * w)
    label = np.empty((m + 2) * w, dtype=np.int8)  # filled by a loop: np.full compiled for 0.3 s on a first run
    for p in range((m + 2) * w):
        label[p] = BORDER
    lists = np.empty((5, START_CAPACITY * (m + n)), dtype=np.int64)
    counts = np.zeros(5, dtype=np.int64)
    unbridged = False
    for i in range(m):
        for j in range(n):
            p = (i + 1) * w + j + 1
            v = phi[i, j]
            work[p] = v
            if -0.5 <= v <= 0.5:
                label[p] = 0
                lists = _push(lists, counts, 2, p)
                continue
            side = FAR if v > 0.0 else -FAR
            label[p] = side
            # a sign change with no zero point between (not a distance: steeper somewhere); rare
            unbridged |= label[p - 1] == -side or label[p - w] == -side
    if unbridged:
        lists = _bridged(work, label, lists, counts, m, n)
    for layer in (1, 2):
        for side in (-1, 1):
            row = 2 + side * (layer - 1)
            out = 2 + side * layer
            for q in range(counts[row]):
                p = lists[row, q]
                for r in (p - w, p + w, p - 1, p + 1):
                    if label[r] == side * FAR and (work[r] > 0.0) == (side > 0):
                        label[r] = side * layer
                        lists = _push(lists, counts, out, r)
            for q in range(counts[out]):
                work[lists[out, q]] = _from_inner(work, label, lists[out, q], w, side * (layer - 1), side)
    return work, label, lists, counts


@njit(cache=True, nogil=True)
def _bridged(work, label, lists, counts, m, n):
    """Of each such pair the pixel nearer zero joins the zero layer, its value clipped to +-0.5.

    In raster order, each pixel against its left then its upper neighbour
    (a pixel the left pair put in the zero layer is not compared again).
    """
    w = n + 2
    for i in range(m):
        for j in range(n):
            p = (i + 1) * w + j + 1
            for q in (p - 1, p - w):
                if label[p] != 0 and label[q] == -label[p]:
                    nearer = p if abs(work[p]) < abs(work[q]) else q
                    work[nearer] = min(0.5, max(-0.5, work[nearer]))
                    label[nearer] = 0
                    lists = _push(lists, counts, 2, nearer)
    return lists


@njit(cache=True, nogil=True, inline="always")
def _from_inner(work, label, p, w, inner, side):
    """The unit-step value of ``p`` from its neighbours labelled ``inner`` (nearest to the zero level).

    Outside (``side`` > 0) the least neighbour value plus one, inside the
    greatest minus one; ``side * 2 * FAR`` when there is no such neighbour.
    """
    best = side * 2.0 * FAR
    for r in (p - w, p + w, p - 1, p + 1):
        if label[r] == inner:
            v = work[r] + side
            best = min(best, v) if side > 0 else max(best, v)
    return best


@njit(cache=True, nogil=True)
def evolve_sparse(
    phi, image, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon, anchor,
    anchor_weight, hold, dt, reach, iterations, speck_area,
):  # fmt: skip
    """A whole sparse-field evolution with fixed region means, in one call (no GIL, no interpreter).

    :func:`sparse_steps`, then components and holes below ``speck_area``
    pixels dropped, then one exact :func:`signed_distance` out to ``reach``.
    ``phi`` must be a signed distance (at least out to 2.5 px); it is not
    modified.
    """
    out = sparse_steps(
        phi, image, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon, anchor,
        anchor_weight, hold, dt, iterations,
    )  # fmt: skip
    if speck_area > 0.0:
        flip_specks(out, speck_area)
    return signed_distance(out, reach)


@njit(cache=True, nogil=True)
def sparse_steps(
    phi, image, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon, anchor,
    anchor_weight, hold, dt, iterations,
):  # fmt: skip
    """``iterations`` sparse-field steps from the signed distance ``phi``: the new (M, N) level set.

    The speed is :func:`~pfseg.levelset.kernels.band.band_steps`'s, on the
    zero layer only; each step changes a value by at most ``MAX_CHANGE``.
    The result holds the zero layer's values, the layers' unit-step values
    and, beyond, values of the right sign only.
    """
    m, n = phi.shape
    w = n + 2
    work, label, lists, counts = sparse_layers(phi)
    grid = work.reshape(m + 2, w)
    moved = np.empty_like(lists)  # status lists: the points bound for layer L at row L + 2
    n_moved = np.zeros(5, dtype=np.int64)
    held = hold.shape[0] == m and hold.shape[1] == n
    for _ in range(iterations):
        if counts[2] == 0:
            break
        speed = np.empty(counts[2])
        for q in range(counts[2]):
            p = lists[2, q]
            gi = p // w
            gj = p - gi * w
            i = gi - 1
            j = gj - 1
            speed[q] = speed_at(
                grid, gi, gj, 1, m, 1, n, image, i, j, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region,
                w_edge, mu, balloon, anchor, anchor_weight, held and hold[i, j],
            )  # fmt: skip
        n_moved[:] = 0
        moved = _move_zero_layer(work, lists, counts, moved, n_moved, speed, dt)
        moved = _update_layers(work, label, lists, counts, moved, n_moved, w)
        lists, moved = _settle(work, label, lists, counts, moved, n_moved, w)
    return np.ascontiguousarray(grid[1 : m + 1, 1 : n + 1])


@njit(cache=True, nogil=True)
def _move_zero_layer(work, lists, counts, moved, n_moved, speed, dt):
    """Step the zero layer's values; points leaving [-0.5, 0.5] go to the status lists of layers -1/+1."""
    keep = 0
    for q in range(counts[2]):
        p = lists[2, q]
        v = work[p] + min(MAX_CHANGE, max(-MAX_CHANGE, dt * speed[q]))
        work[p] = v
        if v > 0.5:
            moved = _push(moved, n_moved, 3, p)
        elif v < -0.5:
            moved = _push(moved, n_moved, 1, p)
        else:
            lists[2, keep] = p
            keep += 1
    counts[2] = keep
    return moved


@njit(cache=True, nogil=True)
def _update_layers(work, label, lists, counts, moved, n_moved, w):
    """Layers +-1 from the zero layer, then +-2 from +-1, by unit steps; points out of range change layer.

    A point of layer ``side * layer`` whose value falls to ``layer - 0.5``
    or below (in distance from the zero level) moves one layer in, above
    ``layer + 0.5`` (or without a neighbour in the layer inside it) one
    layer out, out of the layers from layer 2.  Labels change only in
    :func:`_settle`, so every point of a step is judged by the layers as
    they were.
    """
    for layer in (1, 2):
        for side in (-1, 1):
            row = 2 + side * layer
            keep = 0
            for q in range(counts[row]):
                p = lists[row, q]
                v = _from_inner(work, label, p, w, side * (layer - 1), side)
                s = side * v
                if s <= FAR:  # a neighbour in the layer inside: the unit-step value
                    work[p] = v
                if s <= layer - 0.5:
                    moved = _push(moved, n_moved, 2 + side * (layer - 1), p)
                elif s <= layer + 0.5:
                    lists[row, keep] = p
                    keep += 1
                elif layer == 1:
                    moved = _push(moved, n_moved, 2 + 2 * side, p)
                else:
                    label[p] = side * FAR
                    work[p] = side * FAR
            counts[row] = keep
    return moved


@njit(cache=True, nogil=True)
def _settle(work, label, lists, counts, moved, n_moved, w):
    """Put the moved points in their new layers; pixels beyond a new layer +-1 point join layer +-2.

    Those pixels get their unit-step value once every new layer +-1 point
    is labelled, so the result does not depend on the lists' order.
    """
    for row in (2, 1, 3, 0, 4):
        layer = row - 2
        first_new = n_moved[row + layer] if layer == 1 or layer == -1 else 0
        for q in range(n_moved[row]):
            p = moved[row, q]
            label[p] = layer
            lists = _push(lists, counts, row, p)
            if layer == 1 or layer == -1:
                for r in (p - w, p + w, p - 1, p + 1):
                    if label[r] == layer * FAR:
                        label[r] = 2 * layer
                        moved = _push(moved, n_moved, row + layer, r)
        if layer == 1 or layer == -1:
            for q in range(first_new, n_moved[row + layer]):
                r = moved[row + layer, q]
                work[r] = _from_inner(work, label, r, w, layer, layer)
    return lists, moved
