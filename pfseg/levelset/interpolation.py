"""The shape key outlines imply between them: the keys morphed into each other along a centroid path.

A user who outlines every k-th slice expects the slices between to look like
the outlines on either side, moved to where the structure is.  For each pair
of neighbouring keys:

1. both keys' signed distances are moved so their centroids meet halfway;
2. a smooth displacement field takes the lower one onto the upper one
   (SimpleITK's diffeomorphic demons on the distances clamped to
   ``MORPH_CLAMP`` pixels, ``MORPH_ITERATIONS`` iterations, a Gaussian of
   ``MORPH_SIGMA`` pixels on the field);
3. a slice at ``w`` of the way gets the lower key moved ``w`` of the field
   and the upper key moved back ``1 - w`` of it, blended ``(1 - w, w)``,
   then moved to the structure's centroid path at that slice: a cubic Hermite
   curve through every key's centroid with Catmull-Rom tangents;
4. the blend's level shifted so that its inside has the area the keys imply
   there (:func:`implied_area`: the same cubic curve through the keys' areas).
   Blending two distances shrinks what lies inside one key and not the other,
   so a blend alone comes out smaller than both keys where their shapes
   differ, and a structure that swells between two keys is missed.

Steps 1-3 are for keys that are each one piece.  Where either key has
several (a sagittal slice through a caudate or a hippocampus cuts it in two,
and a part appears or ends between keys), the centroid is between the parts
and says where none of them is: the two distances are blended where they
are (``(1 - w, w)``), then step 4.

Measured on the 17 Colin27 structures of ``benchmarks/interp.py`` (mean Dice on
the slices between keys at every 5th / 10th / 20th slice; these cases have no
held-out split): blending the distances as they are gives 0.906 / 0.788 /
0.534, moving them to a straight centroid path 0.903 / 0.817 / 0.651, to the
cubic path 0.902 / 0.820 / 0.667, and morphing as above 0.907 / 0.840 / 0.686
(four settings of the demons tried, clamp 5-12 px, 50-200 iterations, sigma
1-2 px: all within 0.007 of each other at every spacing).  On all 20 cases
(the 17 and the three of the MNI template), the level shifted to the areas'
straight line gives 0.913 / 0.863 / 0.735 against 0.909 / 0.836 / 0.685
unshifted, and to their cubic curve 0.914 / 0.867 / 0.751; adding the
distances' own cubic Hermite term on top gave nothing (within 0.001).  With
the sagittal slicings added (29 development cases, keys every 3rd / 5th /
10th / 20th slice, the shape alone): steps 1-4 for every pair 0.924 / 0.897 /
0.839 / 0.659, the plain blend with the implied area for every pair 0.929 /
0.903 / 0.839 / 0.662, and steps 1-3 only for pairs of one-piece keys as
here 0.928 / 0.903 / 0.846 / 0.668 (chosen on these; the same run printed
the held-out cases' 0.906 / 0.875 / 0.813 / 0.607, 0.914 / 0.882 / 0.809 /
0.599 and 0.911 / 0.881 / 0.812 / 0.608).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .sdf import sdf_from_mask

MORPH_CLAMP = 10.0  # pixels: the distances beyond are flat, so the field follows the outline, not far-off values
MORPH_ITERATIONS = 100
MORPH_SIGMA = 1.5  # pixels: the Gaussian regularising the demons' displacement field
# the implied area kept within these multiples of the smaller and the larger of the two keys' areas: a cubic
# through areas that change steeply can overshoot, below zero or far above both keys
AREA_BOUNDS = (0.5, 2.0)


def bracket(t: float, keys) -> tuple:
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


def implied_area(order, areas, t: float) -> float:
    """The area at slice ``t`` on the cubic curve through the keys' ``areas`` at slices ``order``, kept in bounds."""
    lo, hi, _ = bracket(t, order)
    a_lo, a_hi = areas[order.index(lo)], areas[order.index(hi)]
    cubic = float(centroid_path(order, np.asarray(areas, float)[:, None], t)[0])
    return float(np.clip(cubic, AREA_BOUNDS[0] * min(a_lo, a_hi), AREA_BOUNDS[1] * max(a_lo, a_hi)))


def with_area(sdf: np.ndarray, area: float) -> np.ndarray:
    """``sdf`` minus the level whose inside (``< 0``) holds ``area`` pixels: halfway between two sorted values."""
    n = int(round(min(max(area, 1.0), sdf.size - 1)))
    values = np.partition(sdf.ravel(), (n - 1, n))
    return sdf - 0.5 * (values[n - 1] + values[n])


def morph_field(fixed: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """The displacement (M, N, 2), rows then columns, with ``moving(x + d(x)) ~ fixed(x)`` for two signed distances."""
    import SimpleITK as sitk

    f, m = (sitk.GetImageFromArray(np.clip(a, -MORPH_CLAMP, MORPH_CLAMP).astype(np.float32)) for a in (fixed, moving))
    demons = sitk.DiffeomorphicDemonsRegistrationFilter()
    demons.SetNumberOfIterations(MORPH_ITERATIONS)
    demons.SetStandardDeviations(MORPH_SIGMA)
    return sitk.GetArrayFromImage(demons.Execute(f, m))[..., ::-1].astype(float)  # SimpleITK's (x, y) -> (row, col)


def displaced(image: np.ndarray, field: np.ndarray, scale: float, shift=(0.0, 0.0)) -> np.ndarray:
    """``image`` sampled at ``x + scale * field(x) - shift`` (bilinear, edges extended): moved by ``shift``."""
    rows, cols = np.mgrid[: image.shape[0], : image.shape[1]].astype(float)
    coords = [rows + scale * field[..., 0] - shift[0], cols + scale * field[..., 1] - shift[1]]
    return ndimage.map_coordinates(image, coords, order=1, mode="nearest")


def one_piece(mask: np.ndarray) -> bool:
    """Whether ``mask`` is one connected component (4-connected): a centroid that says where all of it is."""
    return ndimage.label(mask)[1] == 1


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
    dict of int -> (M, N) float64 ndarray, negative inside: not a true distance, its inside the
    implied area.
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
    areas = [float(keys[k].sum()) for k in order]
    whole = {k: one_piece(keys[k]) for k in order}
    zero = np.zeros((*keys[order[0]].shape, 2))
    pairs: dict = {}  # per bridge: both keys moved to their halfway centroid, and the field between them
    out = {}
    for t in targets:
        if not order[0] < t < order[-1] or t in keys:
            raise ValueError(f"target {t} must lie strictly between keys {order[0]} and {order[-1]}, not on one")
        lo, hi, w = bracket(t, order)
        if not (whole[lo] and whole[hi]):  # a part appears or ends between them: blended where they are
            out[t] = with_area((1 - w) * sdf[lo] + w * sdf[hi], implied_area(order, areas, t))
            continue
        half = (centre[lo] + centre[hi]) / 2
        if (lo, hi) not in pairs:
            a = displaced(sdf[lo], zero, 0.0, half - centre[lo])
            b = displaced(sdf[hi], zero, 0.0, half - centre[hi])
            pairs[lo, hi] = (a, b, morph_field(b, a))
        a, b, field = pairs[lo, hi]
        blend = (1 - w) * displaced(a, field, w) + w * displaced(b, field, -(1 - w))
        moved = displaced(blend, zero, 0.0, centroid_path(order, points, t) - half)
        out[t] = with_area(moved, implied_area(order, areas, t))
    return out
