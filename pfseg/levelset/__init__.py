"""Level-set numerics: numba kernels and thin drivers.

Knows nothing of configs, files or random generators.
"""

from .contour import closed_length, extract_contours, mask_polygons, polygon_area, resample_closed
from .energy import STATS_MODES, Flow, edge_map, edges_for, energy, means_and_spread, region_stats
from .evolve import SCHEMES, evolve
from .kernels import POTENTIAL_CODES
from .sdf import area_preserving, band_sdf_from_polygons, drop_specks, reinitialise, sdf_from_mask, sdf_from_polygons

POTENTIALS = tuple(POTENTIAL_CODES)

__all__ = [
    "Flow",
    "area_preserving",
    "band_sdf_from_polygons",
    "drop_specks",
    "POTENTIALS",
    "SCHEMES",
    "STATS_MODES",
    "closed_length",
    "edge_map",
    "edges_for",
    "energy",
    "evolve",
    "extract_contours",
    "mask_polygons",
    "polygon_area",
    "means_and_spread",
    "region_stats",
    "reinitialise",
    "resample_closed",
    "sdf_from_mask",
    "sdf_from_polygons",
]
