"""The whole analysis: masks -> contours -> deformation signal -> K, spectrum, AR models, windows, changes."""

from __future__ import annotations

import numpy as np

from .changes import change_points, k_over_time, windows
from .contours import SIGNALS, contour_sequence, deformation_signal
from .dynamics import harmonic_models, spatial_summary
from .shapes import MIN_FRAMES, MODELS, shape_models
from .spectrum import effective_dimension


def identify(masks, residual=0.05, M=None, signal="normal", max_order=3, window=None, segments=1, model="both"):
    """Effective dimension, spectrum, dynamics and change points of a mask sequence.

    Parameters
    ----------
    masks : (T, R, C) array_like of bool
        One object per frame; the largest component is used.
    residual : float
        Share of the deformation's power left above f_min.
    M : int, optional
        Points per contour (default: the median perimeter in pixels, at least 64).
    signal : {'normal', 'complex'}
    max_order : int
        Largest AR order tried per harmonic.
    window : int, optional
        Deformations per sliding window (default max(8, T // 4)).
    segments : int
        Welch segments of each contour (1: a plain periodogram per frame, Bartlett-averaged over frames).
    model : {'nssa', 'asm', 'both'}
        Landmark shape models fitted to the contours (:mod:`.shapes`): the
        nonstationary shape activity, the Active Shape Model, or both.

    Returns
    -------
    dict in the layout of ``sysid.json`` (plus ``k_over_time``).
    """
    masks = np.asarray(masks, dtype=bool)
    if masks.ndim != 3 or len(masks) < 3:
        raise ValueError(f"need a (T, rows, columns) mask sequence with T >= 3, got shape {masks.shape}")
    if signal not in SIGNALS:
        raise ValueError(f"signal must be one of {SIGNALS}, got {signal!r}")
    if not 0 < residual < 1:
        raise ValueError(f"residual must be in (0, 1), got {residual}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    given = M
    seq = contour_sequence(masks, M)
    M = seq.points.shape[1]
    v = deformation_signal(seq, signal)
    K, f_min, freq, power = effective_dimension(v, residual, segments)
    k_max = int(round(f_min * M))
    models = harmonic_models(v, k_max, max_order, complex_signal=(signal == "complex"))
    W = window or max(8, len(v) // 4)
    W = min(W, len(v))
    translation = np.diff(seq.centroids, axis=0)
    several = [t for t, n in enumerate(seq.components) if n > 1]
    return {
        "M": int(M),
        "M_source": "given" if given is not None else "median perimeter (at least 64)",
        "median_perimeter_px": float(np.median(seq.perimeters)),
        "f_min": float(f_min),
        "K": int(K),
        "residual": float(residual),
        "signal": signal,
        "frames": int(len(masks)),
        "psd": {"freq": [float(f) for f in freq], "power": [float(p) for p in power]},
        "ar": models,
        "spatial_model": spatial_summary(models, K),
        "translation": {
            "mean_velocity_px": [float(x) for x in translation.mean(axis=0)],
            "std_velocity_px": [float(x) for x in translation.std(axis=0)],
            "per_frame": [[round(float(a), 4), round(float(b), 4)] for a, b in translation],
        },
        "window": int(W),
        "windows": windows(v, W, residual),
        "changes": change_points(v, W, residual),
        "k_over_time": k_over_time(v, W, residual),
        # the contours are landmark sequences: M points at equal arclength, centred, start points aligned
        "shape_models": shape_models(seq.points, model) if len(seq.points) >= MIN_FRAMES else None,
        "components": {
            "frames_with_several": several,
            "note": "the largest component of each frame was used" if several else None,
        },
    }


def in_input_frames(result: dict, first: int, n_frames: int) -> dict:
    """sysid's ``result`` of the frames from ``first`` on, its frame numbers made the input's (of ``n_frames``)."""
    for w in result["windows"]:
        w["start"], w["end"] = w["start"] + first, w["end"] + first
    result["changes"] = [t + first for t in result["changes"]]
    tail = n_frames - first - len(result["k_over_time"])
    result["k_over_time"] = [None] * first + result["k_over_time"] + [None] * tail
    result["components"]["frames_with_several"] = [t + first for t in result["components"]["frames_with_several"]]
    if result.get("shape_models") and "jumps" in result["shape_models"].get("nssa", {}):
        result["shape_models"]["nssa"]["jumps"] = [t + first for t in result["shape_models"]["nssa"]["jumps"]]
    return result
