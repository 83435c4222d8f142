"""The JSON reports of every stage: one header, and what each stage's report holds.

A report is what a script reads after a run (``report.json``, ``sysid.json``);
every one starts with :func:`report_header`.  They are built from the
stages' results in memory (:mod:`pfseg.stages`).
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .config import Config, config_to_dict
from .io.common import AXES
from .io.writers import REPORT_SCHEMA_VERSION
from .stages import Smoothed, Tracked

# a lost-frames warning lists at most this many frame indices
LOST_SHOWN = 20


def report_header(stage: str, command: str) -> dict:
    """What every report starts with: schema and pfseg versions, the stage, the command, Python and platform."""
    return {
        "schema_version": REPORT_SCHEMA_VERSION,
        "pfseg_version": __version__,
        "stage": stage,
        "command": command,
        "python": platform.python_version(),
        "platform": sys.platform,
    }


def components(mask) -> int:
    """Number of 4-connected regions of a mask: a contour that split into two shows here."""
    from scipy import ndimage

    return int(ndimage.label(mask)[1])


def frame_report(result, geometry) -> dict:
    """One frame of a track report: index, key, source, area (px, and mm^2 for volumes), components, energy, extras."""
    entry = {
        "index": result.index,
        "key": result.is_key,
        "source": result.source,
        "area_px": result.area,
        "components": components(result.mask),
        "energy": round(result.energy, 6),
        "seconds": round(result.seconds, 5),
    }
    if geometry.is_volume:
        other = [a for a in range(3) if a != AXES[geometry.axis]]
        # (z, y, x) array axes map to ITK spacing (x, y, z) reversed
        sp = geometry.spacing[::-1]
        entry["area_mm2"] = round(result.area * sp[other[0]] * sp[other[1]], 4)
    entry.update({k: round(v, 6) if isinstance(v, float) else v for k, v in result.extra.items()})
    return entry


# init keys added later, with their defaults
LATER_KEYS = {"labels": "each", "coupling": "outside"}


def hashed_init(spec: str, labels=None) -> str:
    """The init as the config hash sees it: the spec, with the objects' names file when one is given."""
    return spec if labels is None else f"{spec} --labels {labels}"


def config_hash(config: Config, input_path, init, seed) -> str:
    """What makes a track what it is: the resolved config, the input, the init spec and the seed (16 hex digits)."""
    resolved = config_to_dict(config)
    # how the frames are read (held or streamed) does not change them, nor the track; nor does the number
    # of threads the particles are tracked in (a batch sets it to each case's share of the cores)
    resolved["input"].pop("stream_above_mb", None)
    resolved["tracker"].pop("workers", None)
    # keys added later leave an earlier run's hash as it was while they are at their defaults (batch resume)
    for key, default in LATER_KEYS.items():
        if resolved["init"].get(key) == default:
            resolved["init"].pop(key)
    doc = {"config": resolved, "input": str(Path(str(input_path)).resolve()), "init": init, "seed": seed}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _stat_print(path: Path) -> list:
    """Size and modification time of a file, or of every file of a folder (not its sub-folders)."""
    files = sorted(f for f in path.iterdir() if f.is_file()) if path.is_dir() else [path]
    return [[f.name, f.stat().st_size, f.stat().st_mtime_ns] for f in files]


def inputs_fingerprint(input_path, init, labels=None) -> str:
    """What the files a track read looked like (16 hex digits), beside :func:`config_hash`, which names them.

    The init mask or label volume and the names file by their content (an
    outline redrawn in place changes it), the input by its files' sizes and
    modification times (a volume is too large to read twice). A batch takes
    a case as complete only when this matches too.
    """
    from .init import spec_path

    doc = {}
    for name, path in (("input", Path(str(input_path))), ("init", spec_path(init)), ("labels", labels)):
        path = None if path is None else Path(path)
        if path is not None and path.exists():
            doc[name] = _stat_print(path) if name == "input" else _file_digest(path)
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def lost_frames(masks, ended=()) -> list:
    """Frames whose mask is empty, but for ``ended`` (beyond the outlines, where the object has ended)."""
    gone = set(int(t) for t in ended)
    return [int(t) for t in np.flatnonzero(~np.asarray(masks).any(axis=(1, 2))) if int(t) not in gone]


def extent(masks) -> list | None:
    """[first, last] frame whose mask is not empty, or None when every mask is."""
    seen = np.flatnonzero(np.asarray(masks).any(axis=(1, 2)))
    return [int(seen[0]), int(seen[-1])] if len(seen) else None


def lost_frames_note(masks, ended=()):
    """A warning naming the frames whose mask is empty (the object left the image or shrank away), or None."""
    lost = lost_frames(masks, ended)
    if not lost:
        return None
    shown = ", ".join(str(t) for t in lost[:LOST_SHOWN]) + (", ..." if len(lost) > LOST_SHOWN else "")
    return f"region lost (empty mask) in {len(lost)} frame(s): {shown}"


def track_report(tracked: Tracked, input_path, command: str) -> dict:
    """The track stage's report (its outputs, suspect frames and timings are added as they are written)."""
    masks = tracked.masks
    note = lost_frames_note(masks, tracked.ended)
    return {
        **report_header("track", command),
        "input": tracked.sequence.describe(),
        "init": tracked.init,
        "config": config_to_dict(tracked.config),
        "config_hash": config_hash(tracked.config, input_path, tracked.init["spec"], tracked.seed),
        "inputs_fingerprint": inputs_fingerprint(input_path, tracked.init["spec"]),
        "seed": tracked.seed,
        "method": tracked.method,
        "status": "lost" if note else "complete",
        "lost_frames": lost_frames(masks, tracked.ended),
        "extent": extent(masks),
        "ended_frames": tracked.ended,
        "warnings": [note] if note else [],
        "frames": [frame_report(r, tracked.sequence.geometry) for r in tracked.frames],
    }


def smooth_report(
    smoothed: Smoothed, config: Config, sequence, init: dict, method: str, smoothed_from: str, command: str
) -> dict:
    """The smooth stage's report: per frame the smoothed area, the draws' distinct particles, Dice with the track."""
    return {
        **report_header("smooth", command),
        "smoothed_from": smoothed_from,
        "input": sequence.describe(),
        "init": init,
        "config": config_to_dict(config),
        "seed": smoothed.smoother.seed,
        "method": method,
        "smoother": {
            "method": smoothed.smoother.method,
            "trajectories": smoothed.smoother.trajectories,
            "moves": smoothed.moves,
        },
        "warnings": [w for w in [lost_frames_note(smoothed.masks, _ended(smoothed)), _unmoved_note(smoothed)] if w],
        "frames": smoothed.frames,
        "mean_dice_tracked_vs_smoothed": round(smoothed.mean_dice, 6),
    }


def _ended(smoothed: Smoothed) -> list:
    """The kept frames whose mask is empty: beyond the outlines, where the object ended."""
    return [t for t in smoothed.kept if not smoothed.masks[t].any()]


def _unmoved_note(smoothed: Smoothed) -> str | None:
    if smoothed.smoother.moves > 0 and smoothed.moves is None:
        return (
            f"smoother.moves: {smoothed.smoother.moves} was not applied: several objects in one run are smoothed "
            "by backward simulation alone (their trackers saw each other's outlines painted into the frames)"
        )
    return None


def sysid_report(result: dict, described: dict, command: str) -> dict:
    """The sysid stage's report: what was read (``described``) and what :func:`pfseg.sysid.identify` found."""
    return {**report_header("sysid", command), "source": described, **result}


# pfseg run's report: a summary of each stage


def smooth_summary(smoothed: Smoothed) -> dict:
    return {
        "method": smoothed.smoother.method,
        "trajectories": smoothed.smoother.trajectories,
        "moves": smoothed.moves,
        "mean_dice_tracked_vs_smoothed": round(smoothed.mean_dice, 6),
        "frames_changed": smoothed.changed,
        "outputs": "smooth/",
    }


def shape_models_summary(ry: dict) -> dict | None:
    """The landmark shape models' one-step errors and NSSA's jumps, from a sysid result (None when not fitted)."""
    models = ry.get("shape_models")
    if not models:
        return None
    out = {name: round(models[name]["error"], 8) for name in ("nssa", "asm") if name in models}
    if "nssa" in models:
        out["nssa_jumps"] = models["nssa"]["jumps"]
    return out


def sysid_summary(ry: dict, source: str) -> dict:
    return {
        "source": source,
        "K": ry["K"],
        "f_min": ry["f_min"],
        "M": ry["M"],
        "changes": ry["changes"],
        "ar_coef": ry["spatial_model"]["ar_coef"],
        "shape_models": shape_models_summary(ry),
        "outputs": "sysid/",
    }


def track_summary(rt: dict, used: Config) -> dict:
    conf = [f.get("confidence") for f in rt["frames"] if f.get("confidence") is not None]
    return {
        "method": rt["method"],
        "K": used.tracker.K if used.tracker.method == "deform_pfmt" else None,
        "frames": len(rt["frames"]),
        "suspect_frames": rt["suspect_frames"],
        "mean_confidence": round(float(np.mean(conf)), 4) if conf else None,
        "warnings": rt["warnings"],
        "outputs": "track/",
    }
