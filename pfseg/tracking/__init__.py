"""Trackers behind one interface: ``start(index, image, mask)`` and ``step(index, image, state)``."""

from .bridge import planned_steps, track_frames
from .frame_result import FrameResult, TrackResult
from .particle import AffinePFMT, Condensation, DeformPFMT
from .quality import assess
from .schedule import run_schedule, schedule
from .single import SingleTracker
from .tracker import Tracker, flow_from_config
from .warm import warm_up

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
