"""What a user has without pfseg to fill the slices between outlined ones: the interpolation anchors.

Each anchor takes the key slices' outlines ``{index: (M, N) bool}`` and the
number of slices, and returns every slice's mask (T, M, N); a key slice is
its outline.  They are written here from their plain definitions, apart from
pfseg's own code, so that a mistake in pfseg cannot make its yardstick agree
with it:

- ``copy_nearest``: each slice takes the outline of its nearest key (the lower on a tie);
- ``sdf_linear``: the signed distances of the two bracketing keys blended linearly (shape-based interpolation,
  Raya & Udupa 1990);
- ``sdf_centroid``: the same after moving both keys' distances so their centroids meet at the linearly
  interpolated centroid (a structure that drifts across the slices keeps its size);
- ``itk_mci``: ITK's MorphologicalContourInterpolator (Albu et al. 2008; 3D Slicer's "fill between slices"
  and ITK-SNAP's interpolation), from PyPI ``itk-morphologicalcontourinterpolation``, an optional extra
  (``pip install '.[bench]'``): without it that column is left out.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def keys_every(n_slices: int, k: int) -> list:
    """Every ``k``-th slice from the first, and the last one, as keys."""
    return sorted(set(range(0, n_slices, k)) | {n_slices - 1})


def bracket(t: int, keys: list) -> tuple:
    """(lower key, upper key, weight of the upper key) of slice ``t``; keys sorted, ``keys[0] <= t <= keys[-1]``."""
    i = int(np.searchsorted(keys, t, side="right")) - 1
    lo = keys[i]
    if lo == t or i + 1 == len(keys):
        return lo, lo, 0.0
    hi = keys[i + 1]
    return lo, hi, (t - lo) / (hi - lo)


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """Euclidean signed distance, negative inside, of a boolean mask (pixel centres)."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return np.full(mask.shape, 1e3)
    if mask.all():
        return np.full(mask.shape, -1e3)
    return ndimage.distance_transform_edt(~mask) - ndimage.distance_transform_edt(mask)


def copy_nearest(keys: dict, n_slices: int) -> np.ndarray:
    order = sorted(keys)
    out = []
    for t in range(n_slices):
        nearest = min(order, key=lambda k: (abs(k - t), k))
        out.append(keys[nearest])
    return np.stack(out)


def sdf_linear(keys: dict, n_slices: int) -> np.ndarray:
    order = sorted(keys)
    sdf = {k: signed_distance(keys[k]) for k in order}
    out = []
    for t in range(n_slices):
        lo, hi, w = bracket(t, order)
        out.append(keys[t] if t in keys else ((1 - w) * sdf[lo] + w * sdf[hi]) < 0)
    return np.stack(out)


def _centroid(mask):
    return np.array(ndimage.center_of_mass(mask)) if mask.any() else None


def sdf_centroid(keys: dict, n_slices: int) -> np.ndarray:
    order = sorted(keys)
    out = []
    for t in range(n_slices):
        if t in keys:
            out.append(keys[t])
            continue
        lo, hi, w = bracket(t, order)
        c_lo, c_hi = _centroid(keys[lo]), _centroid(keys[hi])
        if c_lo is None or c_hi is None:  # an empty end: nothing to align
            out.append(((1 - w) * signed_distance(keys[lo]) + w * signed_distance(keys[hi])) < 0)
            continue
        c = (1 - w) * c_lo + w * c_hi
        a = ndimage.shift(signed_distance(keys[lo]), c - c_lo, order=1, mode="nearest")
        b = ndimage.shift(signed_distance(keys[hi]), c - c_hi, order=1, mode="nearest")
        out.append(((1 - w) * a + w * b) < 0)
    return np.stack(out)


def itk_available() -> bool:
    """Whether ``itk`` is installed (found, not imported: it is only ever loaded in :func:`itk_mci`'s worker)."""
    import importlib.util

    return importlib.util.find_spec("itk") is not None


_ITK_WORKER = None


def _itk_fill(volume: np.ndarray) -> np.ndarray:
    import itk

    f = itk.MorphologicalContourInterpolator.New(itk.image_from_array(volume))
    f.SetAxis(2)  # ITK's index order is (x, y, z): the slices are numpy's first axis
    f.Update()
    return itk.array_from_image(f.GetOutput()) > 0


def itk_mci(keys: dict, n_slices: int) -> np.ndarray:
    """ITK's interpolation, run in a worker process of its own.

    With ``itk`` and SimpleITK (which pfseg uses) loaded in one process, two
    of six full benchmark runs ended in a heap-corruption abort at exit
    (``malloc_consolidate(): unaligned fastbin chunk``) after writing their
    tables; kept in its own process, ``itk`` never meets the other.
    """
    global _ITK_WORKER
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if _ITK_WORKER is None:
        _ITK_WORKER = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    first = next(iter(keys.values()))
    volume = np.zeros((n_slices, *first.shape), np.uint8)
    for k, m in keys.items():
        volume[k] = m
    out = _ITK_WORKER.submit(_itk_fill, volume).result()
    for k, m in keys.items():
        out[k] = m
    return out


ANCHORS = {
    "copy_nearest": copy_nearest,
    "sdf_linear": sdf_linear,
    "sdf_centroid": sdf_centroid,
    "itk_mci": itk_mci,
}


def available_anchors() -> list:
    return [name for name in ANCHORS if name != "itk_mci" or itk_available()]
