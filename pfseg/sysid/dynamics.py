"""Temporal dynamics of the retained harmonics: an AR(p) model per Fourier coefficient, order by AIC.

For a contour whose deformation is stationary around the curve, the
Fourier coefficients of the deformation are uncorrelated, so each retained
harmonic gets its own AR model ``a_t = phi_1 a_{t-1} + ... + phi_p a_{t-p} + e_t``
(real coefficients; the real and imaginary parts of a complex coefficient
are two series sharing them), fitted by least squares, the order chosen by
AIC among 1..max_order.  The spatial-domain equivalent is a circulant
transition matrix, diagonal in the Fourier basis.
"""

from __future__ import annotations

import numpy as np


def harmonic_series(signal, harmonics):
    """(T, len(harmonics)) complex Fourier coefficients of the (T, M) signal at the given (signed) harmonics."""
    M = signal.shape[1]
    X = np.fft.fft(signal, axis=1) / M
    return X[:, np.asarray(harmonics) % M]


def fit_ar(series, max_order=3):
    """Least-squares AR(p) of a complex (or real) series, the order by AIC in 1..max_order.

    Returns a dict with ``order``, ``coefficients`` (phi_1..phi_p), ``noise_var``
    (E|e|^2) and ``aic``; None when the series is too short for an AR(1).
    """
    x = np.asarray(series)
    x = x - x.mean()
    parts = [x.real, x.imag] if np.iscomplexobj(x) and np.any(x.imag) else [x.real]
    best = None
    for p in range(1, max_order + 1):
        if len(x) - p < p + 2:
            break
        rows = [np.column_stack([part[p - k - 1 : len(part) - k - 1] for k in range(p)]) for part in parts]
        A = np.vstack(rows)
        y = np.concatenate([part[p:] for part in parts])
        phi, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y - A @ phi
        n = len(y)
        var = float(resid @ resid / n)
        aic = n * np.log(max(var, 1e-300)) + 2 * p
        if best is None or aic < best["aic"]:
            best = {"order": p, "coefficients": [float(c) for c in phi], "noise_var": var * len(parts), "aic": aic}
    return best


def harmonic_models(signal, k_max, max_order=3, complex_signal=False):
    """An AR model per retained harmonic (1..k_max, both signs for a complex signal), strongest first."""
    harmonics = list(range(1, k_max + 1))
    if complex_signal:
        harmonics = [h for k in harmonics for h in (k, -k)]
    if not harmonics:
        return []
    X = harmonic_series(signal, harmonics)
    power = (np.abs(X) ** 2).mean(axis=0)
    models = []
    for j in np.argsort(-power):
        fit = fit_ar(X[:, j], max_order)
        if fit is None:
            continue
        models.append(
            {
                "harmonic": int(harmonics[j]),
                "power": float(power[j]),
                "order": fit["order"],
                "coefficients": fit["coefficients"],
                "noise_var": fit["noise_var"],
            }
        )
    return models


def spatial_summary(models, K):
    """The equivalent spatial-domain model: a circulant A, summarised by its power-weighted AR(1) part."""
    if not models:
        return {"K": K, "ar_coef": None, "noise_var": 0.0}
    w = np.array([m["power"] for m in models])
    phi1 = np.array([m["coefficients"][0] for m in models])
    return {
        "K": K,
        "ar_coef": float(np.sum(w * phi1) / max(w.sum(), 1e-300)),
        "noise_var": float(sum(m["noise_var"] for m in models)),
        "form": "v_t = A v_(t-1) + n_t on the contour, A circulant: diagonal in the Fourier basis with each "
        "retained harmonic's AR coefficients; n_t with the harmonics' noise variances",
    }
