"""System identification (docs/method.md, section 5): how many dimensions the deformation uses, and how it evolves."""

from .analysis import identify
from .spectrum import effective_dimension, f_min_of, k_from_fmin, power_spectrum

__all__ = ["effective_dimension", "f_min_of", "identify", "k_from_fmin", "power_spectrum"]
