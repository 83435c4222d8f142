"""Region measures of a level set, compiled: error potentials, region energies, contour length and edge
integral, moments, sign differences between level sets, bounding boxes and the particles' weighted mean.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .contours import zero_segments

SQUARED, LORENTZIAN, LECLERC, TRUNCATED = 0, 1, 2, 3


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
    return (
        (1 - fr) * (1 - fc) * img[r0, c0]
        + (1 - fr) * fc * img[r0, c1]
        + fr * (1 - fc) * img[r1, c0]
        + fr * fc * img[r1, c1]
    )
