"""Numba kernels of the level-set core.

Plain loops over pixels or segments, compiled with ``cache=True``.  Every
kernel has a NumPy reference in ``tests/levelset`` and is checked against
it.  Kernels take arrays of the dtypes their drivers guarantee
(float64 images and level sets, int64 index lists) and never allocate more
than their output; validation lives in the drivers.

Sign convention: the level set ``phi`` is negative inside the region.

Grouped by concern: :mod:`.measures`, :mod:`.distance`, :mod:`.contours`, :mod:`.components`,
:mod:`.band`, :mod:`.sparse`, :mod:`.moves`, :mod:`.interpolants`; this package gathers their public kernels so that
``kernels.<name>`` reads the same everywhere.  The smoother's kernel lives in
:mod:`pfseg.smoothing.kernels`.
"""

from .band import apply_update, band_speed, band_steps, curvature_at, evolve_fixed
from .components import fill_isolated, flip_specks, speck_pixels, unsupported_components
from .contours import arclength_segments, zero_contours, zero_segments
from .distance import band_distance, band_distance_values, band_of, fill_polygons, signed_distance
from .interpolants import interpolant_values, periodic_spline_values, trigonometric_values
from .measures import (
    LECLERC,
    LORENTZIAN,
    POTENTIAL_CODES,
    SQUARED,
    TRUNCATED,
    length_and_edge,
    region_box,
    region_energy,
    region_moments,
    rho,
    seen_sign_differences,
    sign_differences,
    weighted_mean_probability,
    window_energy,
)
from .moves import affine_move, deform_move, moved_level_set, warp_affine
from .sparse import evolve_sparse, sparse_layers, sparse_steps

__all__ = [
    "LECLERC",
    "LORENTZIAN",
    "POTENTIAL_CODES",
    "SQUARED",
    "TRUNCATED",
    "affine_move",
    "apply_update",
    "arclength_segments",
    "band_distance",
    "band_distance_values",
    "band_of",
    "band_speed",
    "band_steps",
    "curvature_at",
    "deform_move",
    "evolve_fixed",
    "evolve_sparse",
    "fill_isolated",
    "fill_polygons",
    "flip_specks",
    "interpolant_values",
    "length_and_edge",
    "moved_level_set",
    "periodic_spline_values",
    "region_box",
    "region_energy",
    "region_moments",
    "rho",
    "seen_sign_differences",
    "sign_differences",
    "sparse_layers",
    "sparse_steps",
    "signed_distance",
    "speck_pixels",
    "trigonometric_values",
    "unsupported_components",
    "warp_affine",
    "weighted_mean_probability",
    "window_energy",
    "zero_contours",
    "zero_segments",
]
