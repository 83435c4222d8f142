"""The spatial power spectrum of the deformation and the effective dimension K it implies (docs/method.md, section 5).

The periodogram of each frame's deformation signal (M points around the
contour) is averaged over frames (Bartlett), or over Welch segments of the
contour.  ``f_min`` is the smallest frequency such that the power at
|frequency| above it is at most ``residual`` of the total; by Nyquist the
deformation then needs ``K = ceil(2 * f_min * M)`` basis points (the
worked example in docs/method.md: M = 178, f_min = 0.0332 gives K = 12).
"""

from __future__ import annotations

import math

import numpy as np


def k_from_fmin(f_min, M):
    """``K = ceil(2 * f_min * M)``, the number of basis points that resolve frequencies up to f_min."""
    if M < 1 or f_min < 0:
        raise ValueError(f"need M >= 1 and f_min >= 0, got {M}, {f_min}")
    return int(math.ceil(2.0 * f_min * M - 1e-9))


def power_spectrum(signal, segments=1):
    """One-sided power per harmonic |k| = 0..M//2 of the (T, M) signal, averaged over frames.

    ``segments`` > 1 averages Welch periodograms of that many half-overlapping
    Hann-windowed pieces of each contour instead (smoother, coarser).
    Returns (freq (H,) cycles per point, power (H,)) with power summed over +k and -k.

    Written with NumPy's FFT rather than ``scipy.signal``: a contour is
    periodic, so its Welch pieces wrap around its start (``scipy.signal.welch``
    does not wrap), the plain periodogram is one FFT line, and importing
    ``scipy.signal`` costs 0.3-1.0 s (``python -X importtime``).
    """
    signal = np.atleast_2d(signal)
    T, M = signal.shape
    if segments <= 1:
        P = np.abs(np.fft.fft(signal, axis=1)) ** 2 / M
        return _one_sided(P.mean(axis=0), M)
    L = max(8, 2 * M // (segments + 1))
    step = max(1, L // 2)
    window = np.hanning(L)
    pieces = [np.roll(signal, -s, axis=1)[:, :L] * window for s in range(0, M, step)][:segments]
    P = np.mean([np.abs(np.fft.fft(p, axis=1)) ** 2 / (window**2).sum() for p in pieces], axis=0).mean(axis=0)
    freq, power = _one_sided(P, L)
    return freq, power * (M / L)


def _one_sided(P, M):
    k = np.arange(M // 2 + 1)
    power = P[k].copy()
    mirror = (k > 0) & (2 * k != M)  # every k with a distinct -k
    power[mirror] += P[(M - k[mirror]) % M]
    return k / M, power


def f_min_of(freq, power, residual):
    """The smallest frequency f (a harmonic) such that the power above f is at most ``residual`` of the total."""
    if not 0 < residual < 1:
        raise ValueError(f"residual must be in (0, 1), got {residual}")
    total = power.sum()
    if total <= 0:
        return 0.0
    above = total - np.cumsum(power)  # power at frequencies strictly above freq[i]
    return float(freq[int(np.flatnonzero(above <= residual * total)[0])])


def effective_dimension(signal, residual=0.05, segments=1):
    """(K, f_min, freq, power) of a (T, M) deformation signal."""
    M = np.atleast_2d(signal).shape[1]
    freq, power = power_spectrum(signal, segments)
    f_min = f_min_of(freq, power, residual)
    return k_from_fmin(f_min, M), f_min, freq, power
