"""Trackers behind one interface: ``start(index, image, mask)`` and ``step(index, image, state)``."""

from .base import FrameResult, Tracker, TrackResult, flow_from_config, run_schedule, schedule, warm_up
from .bridge import planned_steps, track_frames
from .particle import AffinePFMT, Condensation, DeformPFMT
from .quality import assess
from .single import SingleTracker

TRACKERS = {cls.name: cls for cls in (DeformPFMT, AffinePFMT, Condensation, SingleTracker)}

__all__ = [
    "TRACKERS",
    "FrameResult",
    "TrackResult",
    "Tracker",
    "assess",
    "flow_from_config",
    "run_schedule",
    "planned_steps",
    "schedule",
    "track_frames",
    "warm_up",
]
