"""Basis interpolants along a contour's arclength, compiled: periodic cubic splines and trigonometric
series (values and second derivatives).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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
