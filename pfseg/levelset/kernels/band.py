"""Narrow-band evolution, compiled: curvature, the per-pixel speed of the region/edge/length flow, the
update, and whole evolutions with a fixed band.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .components import _fill_isolated, flip_specks
from .distance import band_of, reinitialise_in_place
from .measures import rho


@njit(cache=True, nogil=True, inline="always")
def curvature_at(phi, i, j):
    """Mean curvature div(grad phi / |grad phi|) at (i, j), central differences, clipped to [-1, 1].

    Neighbours beyond the grid are taken as the nearest pixel of the grid;
    returns ``(kappa, phi_r, phi_c, |grad phi|)``.
    """
    m, n = phi.shape
    return curvature_within(phi, i, j, 0, m - 1, 0, n - 1)


@njit(cache=True, nogil=True, inline="always")
def curvature_within(phi, i, j, r_lo, r_hi, c_lo, c_hi):
    """:func:`curvature_at` with the neighbours clamped to rows r_lo..r_hi and columns c_lo..c_hi."""
    ip = min(i + 1, r_hi)
    im = max(i - 1, r_lo)
    jp = min(j + 1, c_hi)
    jm = max(j - 1, c_lo)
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
def band_speed(
    phi,
    image,
    g,
    g_r,
    g_c,
    rows,
    cols,
    c_in,
    c_out,
    potential,
    scale,
    norm,
    w_region,
    w_edge,
    mu,
    balloon,
    anchor,
    anchor_weight,
    hold,
):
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
    m, n = phi.shape
    held = hold.shape[0] == m and hold.shape[1] == n
    for k in range(rows.shape[0]):
        i = rows[k]
        j = cols[k]
        out[k] = speed_at(
            phi, i, j, 0, m - 1, 0, n - 1, image, i, j, g, g_r, g_c, c_in, c_out, potential, scale, norm,
            w_region, w_edge, mu, balloon, anchor, anchor_weight, held and hold[i, j],
        )  # fmt: skip
    return out


@njit(cache=True, nogil=True, inline="always")
def speed_at(
    grid, gi, gj, r_lo, r_hi, c_lo, c_hi, image, i, j, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region,
    w_edge, mu, balloon, anchor, anchor_weight, held,
):  # fmt: skip
    """:func:`band_speed` of one pixel: the level set ``grid`` at (gi, gj), neighbours clamped to the
    rows r_lo..r_hi and columns c_lo..c_hi; the image, edge maps and anchor at (i, j); ``held``: only the pull.

    (The sparse field keeps its level set on a framed grid, hence the two pairs of indices.)
    """
    value = grid[gi, gj]
    if held:
        return -anchor_weight * (value - anchor[i, j]) if anchor_weight > 0.0 else 0.0
    kappa, pr, pc, grad = curvature_within(grid, gi, gj, r_lo, r_hi, c_lo, c_hi)
    force = mu * kappa
    if w_region > 0.0:
        y = image[i, j]
        f = (rho(y - c_in, potential, scale) - rho(y - c_out, potential, scale)) / norm
        force += w_region * min(1.0, max(-1.0, f))
    advect = 0.0
    if w_edge > 0.0:
        force += w_edge * g[i, j] * (kappa - balloon)
        advect = w_edge * (g_r[i, j] * pr + g_c[i, j] * pc)
    out = force * grad + advect
    if anchor_weight > 0.0:
        out -= anchor_weight * (value - anchor[i, j])
    return out


@njit(cache=True, nogil=True)
def apply_update(phi, rows, cols, speed, dt, clamp):
    """phi[band] += dt * speed, clamped to [-clamp, clamp] (in place)."""
    for k in range(rows.shape[0]):
        v = phi[rows[k], cols[k]] + dt * speed[k]
        phi[rows[k], cols[k]] = min(clamp, max(-clamp, v))


@njit(cache=True, nogil=True)
def band_steps(
    phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon, anchor,
    anchor_weight, hold, dt, clamp, n_steps,
):  # fmt: skip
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
def evolve_fixed(
    phi, image, g, g_r, g_c, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon, anchor,
    anchor_weight, hold, dt, band_width, reach, iterations, reinit_every, speck_area, settle_share, settle_min_px,
):  # fmt: skip
    """A whole narrow-band evolution with fixed region means, in one call (no GIL, no interpreter).

    ``reinit_every`` steps of :func:`band_steps` on the band |phi| < band_width,
    then :func:`signed_distance` and a new band, until ``iterations`` steps
    are done; components and holes below ``speck_area`` pixels are dropped
    (:func:`flip_specks`) before the last reinitialisation.  With
    ``settle_share`` > 0 it stops early once the region settles: fewer than
    ``max(settle_min_px, settle_share * area)`` pixels changed side over
    the last ``reinit_every`` steps.  ``phi`` must be a signed distance out
    to ``reach`` already; it is not modified.  Returns (a new array, a
    signed distance out to ``reach``; the number of steps run).
    """
    phi = phi.copy()
    scratch = np.empty(phi.shape)  # the reinitialisations' squared distances, one array for all of them
    # between steps the band and its neighbours (up to a diagonal step beyond) need exact distances, no more:
    # the same evolution as reinitialising out to reach, on a smaller box per segment
    inner = min(reach, band_width + 1.5)
    done = 0
    area = 0
    if settle_share > 0.0:
        for i in range(phi.shape[0]):
            for j in range(phi.shape[1]):
                if phi[i, j] < 0.0:
                    area += 1
    while done < iterations:
        rows, cols = band_of(phi, band_width)
        if rows.shape[0] == 0:
            break
        steps = min(reinit_every, iterations - done)
        before = np.empty(rows.shape[0] if settle_share > 0.0 else 0, dtype=np.bool_)
        for k in range(before.shape[0]):
            before[k] = phi[rows[k], cols[k]] < 0.0
        band_steps(
            phi, image, g, g_r, g_c, rows, cols, c_in, c_out, potential, scale, norm, w_region, w_edge, mu, balloon,
            anchor, anchor_weight, hold, dt, reach, steps,
        )  # fmt: skip
        done += steps
        settled = False
        if settle_share > 0.0:
            changed = 0
            for k in range(before.shape[0]):
                now = phi[rows[k], cols[k]] < 0.0
                if now != before[k]:
                    changed += 1
                    area += 1 if now else -1
            settled = changed < max(settle_min_px, settle_share * area)
        if settled:
            break
        if done < iterations:
            reinitialise_in_place(phi, inner, scratch)
    specks = flip_specks(phi, speck_area) if speck_area > 0.0 else 0
    if done == 0 and specks == 0:
        return phi, done
    reinitialise_in_place(phi, reach, scratch)
    return phi, done
