"""The JSON reports of every stage: one header, and what each stage's report holds.

A report is what a script reads after a run (``report.json``, ``sysid.json``);
every one starts with :func:`report_header`.  They are built from the
stages' results in memory (:mod:`pfseg.results`).

One shape for one object or several (``schema_version`` 2): every report
lists its objects in ``labels``, each with its value, name, colour, the
folder of its own outputs and its summary.  The root of one object's
output is that object's own report (``folder`` ``"."``); several objects'
root report combines theirs (:func:`root_report`), each object's own report
in its folder.  Numbers of one object stand at the top too (``K``,
``mean_dice_tracked_vs_smoothed``); with several they are null there and
given per object in ``labels``.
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
from .io.axes import AXES
from .io.writers import REPORT_SCHEMA_VERSION
from .labels import ROOT_FOLDER
from .results import Smoothed, Track, Tracked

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
        "warnings": [w for w in [lost_frames_note(smoothed.masks, _ended(smoothed))] if w],
        "frames": smoothed.frames,
        "mean_dice_tracked_vs_smoothed": round(smoothed.mean_dice, 6),
    }


def _ended(smoothed: Smoothed) -> list:
    """The kept frames whose mask is empty: beyond the outlines, where the object ended."""
    return [t for t in smoothed.kept if not smoothed.masks[t].any()]


def sysid_report(result: dict, described: dict, command: str) -> dict:
    """The sysid stage's report: what was read (``described``) and what :func:`pfseg.sysid.identify` found."""
    return {**report_header("sysid", command), "source": described, **result}


def object_entry(label, rep: dict, folder: str) -> dict:
    """An object's line in a report's ``labels``: its label, the folder of its outputs, its report's summary."""
    conf = [f["confidence"] for f in rep.get("frames", []) if f.get("confidence") is not None]
    entry = {
        **label.as_dict(),
        "folder": folder,
        "key_frames": (rep.get("init") or {}).get("key_frames"),
        "status": rep.get("status", "complete"),
        "lost_frames": rep.get("lost_frames", []),
        "suspect_frames": rep.get("suspect_frames", []),
        "mean_confidence": round(float(np.mean(conf)), 4) if conf else None,
        "warnings": rep.get("warnings", []),
    }
    if "mean_dice_tracked_vs_smoothed" in rep:
        entry["mean_dice_tracked_vs_smoothed"] = rep["mean_dice_tracked_vs_smoothed"]
    return entry


def root_report(stage: str, labels, reports: list, head: dict, command: str) -> dict:
    """The report at an output's root: one object's own report, or ``head`` and several objects' combined.

    ``reports`` holds each object's own report (written in its folder when
    there are several); ``head`` the run's input, init, config and seed.
    """
    if len(labels) == 1:
        return {**reports[0], "labels": [object_entry(labels[0], reports[0], ROOT_FOLDER)]}
    entries = [object_entry(lab, rep, lab.folder) for lab, rep in zip(labels, reports)]
    report = {
        **report_header(stage, command),
        **head,
        "status": "complete" if all(e["status"] == "complete" for e in entries) else "lost",
        "labels": entries,
        "suspect_frames": sorted({t for e in entries for t in e["suspect_frames"]}),
        "warnings": [f"{e['name']}: {w}" for e in entries for w in e["warnings"]],
        "frames": combined_frames(labels, reports),
    }
    if stage == "smooth":
        report["mean_dice_tracked_vs_smoothed"] = _mean(entries, "mean_dice_tracked_vs_smoothed")
    return report


def combined_frames(labels, reports: list) -> list:
    """Several objects' frames as one: the area of all and of each, the lowest confidence, suspect if any is."""
    frames: dict = {}
    for lab, rep in zip(labels, reports):
        for f in rep.get("frames", []):
            entry = frames.setdefault(f["index"], {"index": f["index"], "area_px": 0, "area_px_by_label": {}})
            entry["area_px"] += f.get("area_px") or 0
            entry["area_px_by_label"][lab.name] = f.get("area_px")
            if f.get("confidence") is not None:
                entry["confidence"] = min(entry.get("confidence", 1.0), f["confidence"])
                entry["suspect"] = entry.get("suspect", False) or bool(f.get("suspect"))
    return [frames[t] for t in sorted(frames)]


def _mean(entries: list, key: str):
    values = [e[key] for e in entries if e.get(key) is not None]
    return round(float(np.mean(values)), 6) if values else None


# pfseg run's report: a summary of each stage


def track_summary(rt: dict, track: Track) -> dict:
    """The track stage in a run's report (``rt`` the track's root report); K per object in ``labels``."""
    ks = [t.config.tracker.K if t.method == "deform_pfmt" else None for t in track.objects]
    conf = [f.get("confidence") for f in rt["frames"] if f.get("confidence") is not None]
    return {
        "method": rt["method"],
        "K": ks[0] if len(set(ks)) == 1 else None,
        "frames": len(rt["frames"]),
        "suspect_frames": rt["suspect_frames"],
        "mean_confidence": round(float(np.mean(conf)), 4) if conf else None,
        "warnings": rt["warnings"],
        "labels": [{**e, "K": k} for e, k in zip(rt["labels"], ks)],
        "outputs": "track/",
    }


def smooth_summary(rs: dict, smoothed: list[Smoothed]) -> dict:
    """The smooth stage in a run's report (``rs`` the smooth's root report, ``smoothed`` each object's)."""
    one = smoothed[0] if len(smoothed) == 1 else None
    return {
        "method": smoothed[0].smoother.method,
        "trajectories": smoothed[0].smoother.trajectories,
        "moves": None if one is None else one.moves,
        "mean_dice_tracked_vs_smoothed": rs["mean_dice_tracked_vs_smoothed"],
        "frames_changed": sorted({t for s in smoothed for t in s.changed}),
        "labels": rs["labels"],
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


def sysid_entry(label, ry: dict, folder: str) -> dict:
    """An object's line in a sysid report's ``labels``: its label and folder, K, the spectrum's and AR's numbers."""
    return {
        **label.as_dict(),
        "folder": folder,
        "K": ry["K"],
        "f_min": ry["f_min"],
        "M": ry["M"],
        "changes": ry["changes"],
        "ar_coef": ry["spatial_model"]["ar_coef"],
        "shape_models": shape_models_summary(ry),
    }


def sysid_summary(ry: dict, source: str) -> dict:
    """The sysid stage in a run's report (``ry`` the root sysid.json): one object's numbers, and each's in labels."""
    one = ry["labels"][0] if len(ry["labels"]) == 1 else {}
    return {
        "source": source,
        **{key: one.get(key) for key in ("K", "f_min", "M", "changes", "ar_coef", "shape_models")},
        "labels": ry["labels"],
        "outputs": "sysid/",
    }
