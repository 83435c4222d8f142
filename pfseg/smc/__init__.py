"""Sequential Monte Carlo core: weights, resampling, particle history, backward simulation. Knows nothing of images."""

from .backward import BACKWARD
from .history import FrameParticles, ParticleHistory, pack_polygons
from .resampling import RESAMPLING, resample_if_needed
from .weights import Weights

__all__ = [
    "BACKWARD",
    "RESAMPLING",
    "FrameParticles",
    "ParticleHistory",
    "Weights",
    "pack_polygons",
    "resample_if_needed",
]
