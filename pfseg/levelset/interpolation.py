"""The shape key outlines imply between them: signed distances blended along a centroid path.

A user who outlines every k-th slice expects the slices between to look like
the outlines on either side, moved to where the structure is.  Each slice
between two keys gets the two keys' signed distances, each shifted so its
centroid lies on the structure's centroid path, blended linearly by the
slice's position (shape-based interpolation with the keys aligned first).
The path is a cubic Hermite curve through every key's centroid with
Catmull-Rom tangents: measured on the 17 real structures of
``benchmarks/interp.py``, a straight path between the two bracketing keys
gives 0.817 / 0.651 at every 10th / 20th slice and the cubic one 0.821 /
0.665 (a structure such as the hippocampus curves through the slices), and
aligning centroids at all gives 0.788 / 0.534 without it.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .sdf import sdf_from_mask


def bracket(t: int, keys) -> tuple:
    """(lower key, upper key, weight of the upper key) of slice ``t`` with ``keys[0] < t < keys[-1]``, sorted keys."""
    i = int(np.searchsorted(keys, t, side="right")) - 1
    lo, hi = keys[i], keys[i + 1]
    return lo, hi, (t - lo) / (hi - lo)


def centroid_path(times, points, t: float) -> np.ndarray:
    """The cubic Hermite curve through ``points`` (n, 2) at increasing ``times`` (n,), Catmull-Rom tangents, at ``t``.

    The tangent at an inner point is the chord of its two neighbours over
    their time apart, at an end the chord to its one neighbour; with two
    points the curve is the straight line.
    """
    ts, ps = np.asarray(times, float), np.asarray(points, float)
    if len(ts) < 2:
        raise ValueError(f"need at least two points, got {len(ts)}")
    i = min(max(int(np.searchsorted(ts, t, side="right")) - 1, 0), len(ts) - 2)

    def tangent(j):
        a, b = max(j - 1, 0), min(j + 1, len(ts) - 1)
        return (ps[b] - ps[a]) / (ts[b] - ts[a])

    h = ts[i + 1] - ts[i]
    s = (t - ts[i]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * ps[i] + h10 * h * tangent(i) + h01 * ps[i + 1] + h11 * h * tangent(i + 1)


def interpolated_sdfs(keys: dict, targets) -> dict:
    """The signed distance (M, N) of the shape implied at each of ``targets`` by the key outlines ``keys``.

    Parameters
    ----------
    keys : dict of int -> (M, N) bool ndarray
        At least two key outlines, none empty.
    targets : iterable of int
        Slices strictly between the first and the last key, none a key.

    Returns
    -------
    dict of int -> (M, N) float64 ndarray, negative inside.
    """
    order = sorted(keys)
    if len(order) < 2:
        raise ValueError(f"need at least two key outlines, got {len(order)}")
    empty = [k for k in order if not np.any(keys[k])]
    if empty:
        raise ValueError(f"key outlines must not be empty, got an empty one at {empty}")
    sdf = {k: sdf_from_mask(keys[k]) for k in order}
    centre = {k: np.array(ndimage.center_of_mass(keys[k])) for k in order}
    points = np.stack([centre[k] for k in order])
    out = {}
    for t in targets:
        if not order[0] < t < order[-1] or t in keys:
            raise ValueError(f"target {t} must lie strictly between keys {order[0]} and {order[-1]}, not on one")
        lo, hi, w = bracket(t, order)
        c = centroid_path(order, points, t)
        a = ndimage.shift(sdf[lo], c - centre[lo], order=1, mode="nearest")
        b = ndimage.shift(sdf[hi], c - centre[hi], order=1, mode="nearest")
        out[t] = (1 - w) * a + w * b
    return out
