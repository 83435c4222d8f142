"""Overlap of masks: the one Dice every report, benchmark and test of pfseg uses."""

from __future__ import annotations

import numpy as np


def dice(a, b) -> float:
    """Dice overlap ``2 |A & B| / (|A| + |B|)`` of two boolean masks of one shape; 1 when both are empty.

    Parameters
    ----------
    a, b : array_like of bool, same shape

    Returns
    -------
    float in [0, 1]
    """
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"masks must have the same shape, got {a.shape} and {b.shape}")
    total = int(a.sum()) + int(b.sum())
    return 1.0 if total == 0 else 2.0 * int((a & b).sum()) / total
