"""Offline smoothing: backward simulation over the stored particle history (docs/method.md, section 4)."""

from .smoother import Moves, SmoothResult, chains, smooth_history, smoothed_estimate
from .transition import FrameContours, prepared_contour, transition_matrix

__all__ = [
    "FrameContours",
    "Moves",
    "SmoothResult",
    "chains",
    "prepared_contour",
    "smooth_history",
    "smoothed_estimate",
    "transition_matrix",
]
