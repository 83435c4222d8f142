"""Trackers behind one interface: ``start(index, image, mask)`` and ``step(index, image, state)``."""

from .base import FrameResult, TrackResult, flow_from_config, run_schedule, schedule
from .single import SingleTracker

TRACKERS = {SingleTracker.name: SingleTracker}

__all__ = ["TRACKERS", "FrameResult", "TrackResult", "flow_from_config", "run_schedule", "schedule"]
