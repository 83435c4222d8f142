"""What a command reads: the input frames as the config says, and a track output folder read back.

``pfseg run`` hands its stages their inputs in memory; ``pfseg smooth`` and
``pfseg sysid`` on a folder start here instead.  A track output of one
object or of several reads back as one :class:`LoadedTrack`: each object's
report, particles, masks and key frames (:class:`TrackOutput`), the labels,
and the frames re-read from the input the track recorded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import Config, config_from_dict, updated
from .errors import PfsegError
from .io.common import Sequence
from .io.outputs import object_folders, read_mask_folder, read_report, read_track_report, tracked_masks
from .io.readers import SLICED_KINDS, read_sequence
from .labels import ONE_OBJECT, Label
from .smc import ParticleHistory


def read_input(input_path, config: Config) -> Sequence:
    """The frames of ``input_path`` as the config's ``input`` section says to read them."""
    inp = config.input
    return read_sequence(
        input_path,
        axis=inp.axis,
        series=inp.series,
        window=inp.window,
        percentiles=inp.percentiles,
        nan=inp.nan,
        stream_above_mb=inp.stream_above_mb,
    )


@dataclass
class TrackOutput:
    """What ``pfseg smooth`` needs of one object's track output, read back from its files."""

    report: dict
    history: ParticleHistory | None  # None for the single tracker (read back, a track always has one)
    config: Config
    masks: np.ndarray
    key_frames: list
    label: Label

    @property
    def bridged(self) -> list[int]:
        """The frames the track filled between two key frames or ended beyond them (:attr:`Tracked.bridged`)."""
        return [int(f["index"]) for f in self.report.get("frames", []) if f.get("bridge") or f.get("ended")]


@dataclass
class LoadedTrack:
    """A track output folder read back: its root report, each object's :class:`TrackOutput`, the frames."""

    report: dict
    objects: list[TrackOutput]
    sequence: Sequence
    folder: Path

    @property
    def labels(self) -> list[Label]:
        return [x.label for x in self.objects]

    @property
    def config(self) -> Config:
        return self.objects[0].config


def load_track(track_out: Path) -> LoadedTrack:
    """The reports, particles, configs, masks of every object of a ``pfseg track`` output, and its input frames.

    A PfsegError says what is wrong: not a track output, an object's folder
    missing, the input frames gone or changed since they were tracked.
    """
    track_out = Path(track_out)
    root = read_report(track_out, "track")
    stage = root.get("stage", "track")
    if stage == "run":
        raise PfsegError(f"{str(track_out)!r} is a pfseg run output; give its track/ folder ({track_out / 'track'})")
    if stage != "track":
        raise PfsegError(f"{str(track_out)!r} is a {stage} output; smooth the track output it came from")
    folders = object_folders(track_out, root)
    read = [read_track_report(folder) for _, folder in folders]
    recorded = read[0][0].get("input") or {}
    configs = [_config(report, recorded) for report, _ in read]
    sequence = _input_frames(track_out, recorded, configs[0])
    objects = []
    for (label, folder), (report, history), config in zip(folders, read, configs):
        masks = tracked_masks(folder, len(sequence), sequence.frames.shape[1:])
        keys = [int(k) for k in (report.get("init") or {}).get("key_frames", [])]
        objects.append(TrackOutput(report, history, config, masks, keys, label))
    return LoadedTrack(root, objects, sequence, track_out)


def _config(report: dict, recorded: dict) -> Config:
    config = config_from_dict(report.get("config"))
    if recorded.get("kind") not in SLICED_KINDS:  # a track of 2-D frames from before --axis was refused for them
        config = updated(config, "input", axis="z")
    return config


def _input_frames(track_out: Path, recorded: dict, config: Config) -> Sequence:
    """The input a track recorded, read again; a PfsegError when it is gone or no longer what was tracked."""
    source = recorded.get("absolute_path") or recorded.get("path")
    if not source or not Path(source).exists():
        raise PfsegError(
            f"the input frames of {str(track_out)!r} are gone: {source!r} does not exist; "
            "put them back where they were tracked from"
        )
    sequence = read_input(source, config)
    shape = list(sequence.frames.shape[1:])
    if shape != list(recorded.get("frame_shape", shape)) or len(sequence) != recorded.get("n_frames", len(sequence)):
        raise PfsegError(
            f"the input {source!r} changed since it was tracked ({len(sequence)} frames of {shape}, "
            f"tracked {recorded.get('n_frames')} of {recorded.get('frame_shape')}); track it again"
        )
    return sequence


def read_masks(source: Path) -> list:
    """Each object's masks in ``source``: (label, (T, M, N) bool, what was read) per object.

    A track or smooth output gives every object it holds (its root for one,
    ``labels/*`` for several); any other folder is one object's mask images.
    """
    source = Path(source)
    folders = [(ONE_OBJECT, source)]
    if (source / "report.json").is_file():
        report = read_report(source, "track or smooth")
        if report.get("stage") in ("track", "smooth"):
            folders = object_folders(source, report)
    out = []
    for label, folder in folders:
        masks, described = read_mask_folder(folder)
        out.append((label, masks, described))
    return out
