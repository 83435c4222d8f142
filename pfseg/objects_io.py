"""Labelled outputs: the track, smooth, sysid and run of several objects written as one folder.

``OUT/`` holds what a viewer opens: ``masks/NNNN.png`` with the label
values (0 background; uint16 PNGs above 255), ``mask.<ext>`` the label
volume on the input's grid (volumes), ``labels.txt`` (ITK-SNAP's label
description file) and ``labels.ctbl`` (a 3D Slicer colour table),
``overview.png`` with each object in its colour, ``report.json`` and
``report.html``.  ``OUT/labels/<value>_<name>/`` is each object's complete
single-object output (0/255 masks, ``contours.json``, ``report.json``,
``particles.npz``, ...), so ``pfseg smooth`` and ``pfseg sysid`` work on
each object as on any track, and a script can read one object alone.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .config import config_to_dict, updated
from .errors import PfsegError
from .io.html_report import PageInputs
from .io.overview import write_overview
from .io.writers import write_json, write_mask_volume
from .labels import Label, write_itksnap_labels, write_slicer_colours
from .objects import LabelledTrack, label_masks, smooth_objects, union_keys
from .reports import config_hash, hashed_init, inputs_fingerprint, report_header, shape_models_summary

LABEL_FILES = {"itksnap": "labels.txt", "slicer": "labels.ctbl"}


def is_labelled(folder: Path) -> bool:
    """Whether ``folder`` is a labelled track or smooth output (its report lists ``labels``)."""
    try:
        report = json.loads((Path(folder) / "report.json").read_text(encoding="utf-8"))
        return bool(report.get("labels")) and report.get("stage") in ("track", "smooth")
    except (OSError, ValueError, AttributeError):
        return False


def read_labels(folder: Path) -> tuple[dict, list[Label]]:
    """(report, labels) of a labelled output folder; a PfsegError names a missing object folder."""
    report = json.loads((Path(folder) / "report.json").read_text(encoding="utf-8"))
    labels = [Label(int(d["value"]), str(d["name"]), tuple(d["colour"])) for d in report["labels"]]
    for lab in labels:
        if not (Path(folder) / lab.folder / "report.json").is_file():
            raise PfsegError(f"{str(Path(folder) / lab.folder)!r} is missing: the output is incomplete; track again")
    return report, labels


def write_label_outputs(folder: Path, labels, masks, sequence, keys, n_show: int, title: str) -> dict:
    """The combined outputs of several objects' masks ([(T, M, N) bool] per label) in ``folder``; their names."""
    from skimage import io as skio

    combined = label_masks(labels, masks)
    (folder / "masks").mkdir()
    for t, m in enumerate(combined):
        skio.imsave(folder / "masks" / f"{t:04d}.png", m, check_contrast=False)
    volume = write_mask_volume(folder, combined, sequence.geometry)
    write_itksnap_labels(folder / LABEL_FILES["itksnap"], labels)
    write_slicer_colours(folder / LABEL_FILES["slicer"], labels)
    objects = [(lab.name, lab.rgb, m) for lab, m in zip(labels, masks)]
    write_overview(folder / "overview.png", sequence.frames, combined != 0, keys=set(keys), n_show=n_show,
                   title=title, objects=objects)  # fmt: skip
    return {
        "masks": "masks/",
        "mask_volume": volume,
        "label_descriptions": LABEL_FILES["itksnap"],
        "slicer_colour_table": LABEL_FILES["slicer"],
        "overview": "overview.png",
    }


def labelled_report(stage: str, labels, reports: list, head: dict, command: str) -> dict:
    """The report of a labelled output: ``head`` (input, init, config, ...), then each object's summary."""
    entries, frames = [], {}
    for lab, rep in zip(labels, reports):
        conf = [f["confidence"] for f in rep.get("frames", []) if f.get("confidence") is not None]
        entries.append({
            **lab.as_dict(),
            "key_frames": (rep.get("init") or {}).get("key_frames"),
            "status": rep.get("status", "complete"),
            "lost_frames": rep.get("lost_frames", []),
            "suspect_frames": rep.get("suspect_frames", []),
            "mean_confidence": round(float(np.mean(conf)), 4) if conf else None,
            "warnings": rep.get("warnings", []),
        })  # fmt: skip
        for f in rep.get("frames", []):
            entry = frames.setdefault(f["index"], {"index": f["index"], "area_px": {}})
            entry["area_px"][lab.name] = f.get("area_px")
            if f.get("confidence") is not None:
                entry["confidence"] = min(entry.get("confidence", 1.0), f["confidence"])
                entry["suspect"] = entry.get("suspect", False) or bool(f.get("suspect"))
    return {
        **report_header(stage, command),
        **head,
        "status": "complete" if all(e["status"] == "complete" for e in entries) else "lost",
        "labels": entries,
        "suspect_frames": sorted({t for e in entries for t in e["suspect_frames"]}),
        "warnings": [f"{e['name']}: {w}" for e in entries for w in e["warnings"]],
        "frames": [frames[t] for t in sorted(frames)],
    }


def write_labelled_track(folder: Path, lt: LabelledTrack, input_path, command: str, timings: dict, t0: float) -> dict:
    """A labelled track in ``folder``: each object's track output in its sub-folder, the combined outputs; its report."""
    from .pipeline import _finish, _page, write_track

    t_write = time.perf_counter()
    reports = []
    for lab, tracked in zip(lt.labels, lt.tracks):
        sub = folder / lab.folder
        sub.mkdir(parents=True)
        rep = write_track(sub, tracked, input_path, command, {}, time.perf_counter())
        rep["label"] = lab.as_dict()
        write_json(sub / "report.json", rep)
        reports.append(rep)
    head = {
        "input": lt.sequence.describe(),
        "init": lt.init,
        "config": config_to_dict(lt.config),
        "config_hash": config_hash(lt.config, input_path, hashed_init(lt.init["spec"], lt.labels_file), lt.seed),
        "inputs_fingerprint": inputs_fingerprint(input_path, lt.init["spec"], lt.labels_file),
        "seed": lt.seed,
        "method": lt.method,
    }
    report = labelled_report("track", lt.labels, reports, head, command)
    name = Path(str(input_path)).name
    title = f"pfseg {lt.method}: {name} ({len(lt.labels)} objects)"
    report["outputs"] = write_label_outputs(
        folder, lt.labels, [t.masks for t in lt.tracks], lt.sequence, lt.init["key_frames"],
        lt.config.output.overview_frames, title,
    )  # fmt: skip
    _page(folder, report, PageInputs(report, overview=folder / "overview.png"), title)
    _finish(report, dict(timings, **lt.timings), t0, t_write)
    write_json(folder / "report.json", report)
    return report


def smooth_labelled(track_out: Path, out: Path, overrides: dict, overwrite: bool, command: str) -> dict:
    """``pfseg smooth`` of a labelled track: each object smoothed, the smoothed masks kept disjoint."""
    from .io.writers import atomic_output_dir, check_output_dir
    from .stages import load_track_output

    t0 = time.perf_counter()
    report, labels = read_labels(track_out)
    loaded = [load_track_output(track_out / lab.folder) for lab in labels]
    keep = (track_out, loaded[0].sequence.path)
    check_output_dir(out, overwrite, keep)  # the input the track read too, before the slow part
    config = updated(loaded[0].config, "smoother", **overrides)
    timings = {"read": time.perf_counter() - t0}
    smoothed = smooth_objects([x.history for x in loaded], [x.masks for x in loaded],
                              [x.key_frames for x in loaded], config.smoother, [x.bridged for x in loaded])  # fmt: skip
    with atomic_output_dir(out, overwrite, keep) as tmp:
        return write_labelled_smooth(tmp, labels, loaded, smoothed, config, report, str(track_out.resolve()),
                                     command, timings, t0)  # fmt: skip


def write_labelled_smooth(folder, labels, loaded, smoothed, config, track_report, smoothed_from, command,
                          timings, t0) -> dict:  # fmt: skip
    """Each object's smooth output in its sub-folder and the combined outputs; the report.

    ``loaded`` holds each object's track (:class:`~pfseg.stages.TrackOutput`, or anything with its
    ``report``, ``sequence``, ``masks`` and ``key_frames``).
    """
    from .pipeline import _finish, _page, write_smooth
    from .reports import smooth_report

    t_write = time.perf_counter()
    reports = []
    sequence = loaded[0].sequence
    for lab, x, s in zip(labels, loaded, smoothed):
        rep = smooth_report(s, config, sequence, x.report.get("init"), x.report["method"],
                            f"{smoothed_from}/{lab.folder}", command)  # fmt: skip
        rep["label"] = lab.as_dict()
        title = f"pfseg smooth ({config.smoother.method}): {lab.name}"
        (folder / lab.folder).mkdir(parents=True)
        write_smooth(folder / lab.folder, s, config, sequence, x.key_frames, rep, title, {}, time.perf_counter(),
                     (x.report, x.masks))  # fmt: skip
        reports.append(rep)
    head = {"smoothed_from": smoothed_from, "input": sequence.describe(), "init": track_report.get("init"),
            "config": config_to_dict(config), "seed": config.smoother.seed, "method": track_report.get("method"),
            "smoother": {"method": config.smoother.method, "trajectories": config.smoother.trajectories}}  # fmt: skip
    report = labelled_report("smooth", labels, reports, head, command)
    for entry, rep in zip(report["labels"], reports):
        entry["mean_dice_tracked_vs_smoothed"] = rep["mean_dice_tracked_vs_smoothed"]
    title = f"pfseg smooth ({config.smoother.method}): {Path(str(sequence.path)).name} ({len(labels)} objects)"
    keys = union_keys({lab.name: x.key_frames for lab, x in zip(labels, loaded)})
    report["outputs"] = write_label_outputs(folder, labels, [s.masks for s in smoothed], sequence, keys,
                                            config.output.overview_frames, title)  # fmt: skip
    _page(folder, report, PageInputs(report, overview=folder / "overview.png"), title)
    _finish(report, dict(timings, smooth=sum(s.timings["smooth"] for s in smoothed)), t0, t_write)
    write_json(folder / "report.json", report)
    return report


def sysid_labelled(source: Path, out: Path, options: dict, segments: int, overwrite: bool, command: str) -> dict:
    """``pfseg sysid`` of a labelled output: one result per object in its sub-folder, a summary in sysid.json."""
    from .io.outputs import read_mask_folder
    from .io.writers import atomic_output_dir
    from .pipeline import identify_masks

    t0 = time.perf_counter()
    _, labels = read_labels(source)
    results = []
    for lab in labels:
        masks, described = read_mask_folder(source / lab.folder)
        results.append((lab, identify_masks(masks, described, command, segments=segments, **options)))
    with atomic_output_dir(out, overwrite) as tmp:
        return write_labelled_sysid(tmp, results, {"path": str(source), "kind": "labelled output"}, command, t0)


def write_labelled_sysid(folder: Path, results, described: dict, command: str, t0: float) -> dict:
    """Each object's sysid (``sysid.json`` and plots) in its sub-folder, and the summary ``sysid.json``."""
    from .pipeline import write_sysid

    entries = []
    for lab, rep in results:
        write_sysid(folder / lab.folder, rep)
        entries.append({**lab.as_dict(), "K": rep["K"], "f_min": rep["f_min"], "M": rep["M"],
                        "changes": rep["changes"], "ar_coef": rep["spatial_model"]["ar_coef"],
                        "shape_models": shape_models_summary(rep)})  # fmt: skip
    report = {**report_header("sysid", command), "source": described, "labels": entries,
              "timings": {"total": round(time.perf_counter() - t0, 4)}}  # fmt: skip
    write_json(folder / "sysid.json", report)
    return report


def run_labelled(sequence, input_path, out: Path, config, spec, seed, overwrite, progress_factory, command,
                 notice, names, timings: dict, t0: float) -> dict:  # fmt: skip
    """``pfseg run`` of several objects: the labelled track, each object smoothed and identified, into ``out``.

    ``names`` is (the ``--labels`` file's names, its path), both None without one.
    """
    from types import SimpleNamespace

    from .io.writers import atomic_output_dir
    from .pipeline import _page, _stage_folder, identify_masks
    from .stages import track_sequence

    pc = config.pipeline
    if config.tracker.K == "auto":
        raise PfsegError("tracker.K: auto measures one object's K; give a number when the --init holds several objects")
    stages = {}
    with atomic_output_dir(out, overwrite) as tmp:
        t = time.perf_counter()
        lt = track_sequence(sequence, spec, config, seed, None, progress_factory, notice, names=names[0])
        lt.labels_file = None if names[1] is None else str(names[1])
        rt = write_labelled_track(_stage_folder(tmp, "track"), lt, input_path, command, {"read": 0.0}, t)
        timings["track"] = round(time.perf_counter() - t, 4)
        stages["track"] = {"method": rt["method"], "frames": len(rt["frames"]), "labels": rt["labels"],
                           "suspect_frames": rt["suspect_frames"], "warnings": rt["warnings"], "outputs": "track/"}  # fmt: skip
        masks, shown = [tr.masks for tr in lt.tracks], "track"
        if pc.smooth:
            t = time.perf_counter()
            keys = [tr.init["key_frames"] for tr in lt.tracks]
            smoothed = smooth_objects(
                [tr.history for tr in lt.tracks], masks, keys, config.smoother, [tr.bridged for tr in lt.tracks]
            )
            loaded = [SimpleNamespace(report=json.loads((tmp / "track" / lab.folder / "report.json").read_text(
                encoding="utf-8")), sequence=sequence, masks=m, key_frames=k)
                for lab, m, k in zip(lt.labels, masks, keys)]  # fmt: skip
            rs = write_labelled_smooth(_stage_folder(tmp, "smooth"), lt.labels, loaded, smoothed, config, rt,
                                       str((out / "track").resolve()), command, {"read": 0.0}, t)  # fmt: skip
            timings["smooth"] = round(time.perf_counter() - t, 4)
            stages["smooth"] = {"method": config.smoother.method, "labels": rs["labels"], "outputs": "smooth/"}
            shown = "smooth"
            if pc.sysid_source == "smooth":
                masks = [s.masks for s in smoothed]
        if pc.sysid:
            t = time.perf_counter()
            results = []
            for lab, m in zip(lt.labels, masks):
                described = {"path": str(out / pc.sysid_source / lab.folder), "kind": f"{pc.sysid_source} output",
                             "frames": len(m)}  # fmt: skip
                results.append((lab, identify_masks(m, described, command, residual=pc.residual)))
            ry = write_labelled_sysid(tmp / "sysid", results, {"path": str(out / pc.sysid_source)}, command, t)
            timings["sysid"] = round(time.perf_counter() - t, 4)
            stages["sysid"] = {"source": pc.sysid_source, "labels": ry["labels"], "outputs": "sysid/"}
        timings["total"] = round(time.perf_counter() - t0, 4)
        report = {**report_header("run", command), "input": rt["input"], "init": rt["init"], "seed": seed,
                  "config": config_to_dict(config), "labels": rt["labels"], "label_outputs": shown,
                  "suspect_frames": rt["suspect_frames"], "frames": rt["frames"], "stages": stages,
                  "timings": timings}  # fmt: skip
        page = PageInputs(report, overview=tmp / shown / "overview.png", root=tmp, links=shown)
        _page(tmp, report, page, f"pfseg run: {Path(str(input_path)).name} ({len(lt.labels)} objects)")
        write_json(tmp / "report.json", report)
    return report
