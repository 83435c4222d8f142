"""Where the deformation changes: K and the spectrum over sliding windows of frames.

At every frame t with W deformations on each side, K (and f_min) is
measured on the W before and the W after.  How significance is decided:
each side's f_min leaves at most ``residual`` of that side's power above it
by construction; a change is declared where, on the other side, the power
above it is at least ``FACTOR`` times that (the other side's deformation
really uses more harmonics, or fewer) and the two K differ by 2 or more (one
harmonic).  Within a run of such frames the change is placed where that
ratio peaks.  Measured on stationary synthetic sequences (tests), the ratio
stays below 2.5 (K of overlapping windows wanders, the power above f_min
does not)."""

from __future__ import annotations

import numpy as np

from .spectrum import effective_dimension


def _log_distance(p, q):
    p = p / max(p.sum(), 1e-300)
    q = q / max(q.sum(), 1e-300)
    eps = 1e-6
    return float(np.mean(np.abs(np.log(p + eps) - np.log(q + eps))))


def windows(signal, W, residual):
    """K of windows of W deformations, every W // 2 frames: [{start, end, K}] (frame indices, end exclusive)."""
    T = len(signal)
    out = []
    step = max(1, W // 2)
    for a in range(0, max(T - W, 0) + 1, step):
        K, _, _, _ = effective_dimension(signal[a : a + W], residual)
        # row i of the signal is the deformation from frame i to frame i + 1
        out.append({"start": a, "end": a + W + 1, "K": K})
    return out


def k_over_time(signal, W, residual):
    """K of the window of W deformations centred on each frame (None where it does not fit)."""
    T = len(signal)
    ks = [None] * (T + 1)
    for i in range(T - W + 1):
        ks[i + (W + 1) // 2] = effective_dimension(signal[i : i + W], residual)[0]
    return ks


FACTOR = 4.0


def _share_above(freq, power, f):
    total = power.sum()
    return float(power[freq > f + 1e-12].sum() / total) if total > 0 else 0.0


def change_statistic(signal, W, residual):
    """Per frame t (W <= t <= T - W): (ratio, K before, K after); ratio as in the module docstring."""
    T = len(signal)
    fits = {a: effective_dimension(signal[a : a + W], residual) for a in range(0, T - W + 1)}
    out = {}
    for t in range(W, T - W + 1):
        k_l, f_l, freq_l, p_l = fits[t - W]
        k_r, f_r, freq_r, p_r = fits[t]
        ratio = max(_share_above(freq_r, p_r, f_l), _share_above(freq_l, p_l, f_r)) / residual
        out[t] = (ratio, k_l, k_r)
    return out


def change_points(signal, W, residual):
    """Frames where the deformation's spectrum, and with it K, change significantly (see the module docstring)."""
    if len(signal) < 2 * W:
        return []
    stats = change_statistic(signal, W, residual)
    changes, run = [], []
    for t in sorted(stats) + [None]:
        if t is not None:
            ratio, k_l, k_r = stats[t]
            if ratio >= FACTOR and abs(k_l - k_r) >= 2:
                run.append((ratio, t))
                continue
        if run:
            changes.append(max(run)[1] + 1)  # rows from t on are the new deformation: frames t + 1 onwards
        run = []
    return changes
