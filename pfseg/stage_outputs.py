"""Every stage's output folder, for one object or several: the only branch is the folder layout.

One object's outputs sit at the root of ``OUT/``: ``masks/NNNN.png`` (0 and
255), ``mask.<ext>`` on the input's grid (volumes), ``contours.json``,
``overview.png``, ``report.json``, ``report.html``, and a track's
``particles.npz``.  Several objects' root holds what a viewer opens:
``masks/`` with the label values (uint16 PNGs above 255), the label volume,
``labels.txt`` (ITK-SNAP's label description file), ``labels.ctbl`` (a 3D
Slicer colour table) and the overview in each object's colour; and
``OUT/labels/<value>_<name>/`` is each object's complete one-object output,
so ``pfseg smooth`` and ``pfseg sysid`` work on each object as on any track,
and a script can read one object alone.  ``report.json`` has one shape
either way (:func:`pfseg.reports.root_report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

from .config import Config, config_to_dict
from .io.html_report import PageInputs, write_html_report
from .io.overview import write_overview
from .io.writers import write_contours, write_json, write_mask_volume, write_masks
from .labels import ROOT_FOLDER, write_itksnap_labels, write_slicer_colours
from .reports import (
    config_hash,
    hashed_init,
    inputs_fingerprint,
    report_header,
    root_report,
    smooth_report,
    sysid_entry,
    track_report,
)
from .results import Identified, Smoothed, Track, Tracked, label_masks, union_keys

LABEL_FILES = {"itksnap": "labels.txt", "slicer": "labels.ctbl"}


@dataclass
class Written:
    """A stage's output as written: the root report and each object's own report (the same one for one object)."""

    report: dict
    objects: list[dict]


def write_segmentation(folder: Path, masks, probability, sequence, keys, config: Config, title: str) -> dict:
    """The outputs ``track`` and ``smooth`` share, written into ``folder``; returns the report's ``outputs``."""
    write_masks(folder, masks)
    if probability is not None:
        write_masks(folder, probability, folder_name="probability", binary=False)
    volume_name = write_mask_volume(folder, masks, sequence.geometry)
    write_contours(folder / "contours.json", masks, sequence.geometry, config.output.contour_points)
    write_overview(
        folder / "overview.png",
        sequence.frames,
        masks,
        keys=set(keys),
        n_show=config.output.overview_frames,
        title=title,
    )
    return {
        "masks": "masks/",
        "mask_volume": volume_name,
        "contours": "contours.json",
        "overview": "overview.png",
        "probability": "probability/" if probability is not None else None,
    }


def finish(report: dict, timings: dict, t0: float, t_write: float) -> None:
    """The write's and the whole stage's seconds into ``report["timings"]``."""
    timings["write"] = time.perf_counter() - t_write
    timings["total"] = time.perf_counter() - t0
    report["timings"] = {k: round(v, 4) if isinstance(v, float) else v for k, v in timings.items()}


def page_into(folder: Path, report: dict, page: PageInputs, title: str) -> None:
    """``report.html`` into ``folder``, named in ``report``'s outputs; a page that fails is a warning."""
    failed = write_html_report(folder / "report.html", page, title)
    report.setdefault("outputs", {})["report_html"] = None if failed else "report.html"
    if failed:
        report.setdefault("warnings", []).append(failed)


def _object_folder(folder: Path, n_objects: int, label) -> Path:
    """Where an object's own outputs go: the root for one object, its ``labels/`` sub-folder for several."""
    if n_objects == 1:
        return folder
    sub = folder / label.folder
    sub.mkdir(parents=True)
    return sub


def write_track(folder: Path, track: Track, input_path, command: str, timings: dict, t0: float) -> Written:
    """A track's outputs and report in ``folder``: each object's own, then (several) the combined ones."""
    n = len(track.objects)
    if n == 1:
        rep = _write_object_track(
            folder, track.objects[0], input_path, (command, True), {**timings, **track.timings}, t0
        )
        return Written(rep, [rep])
    t_write = time.perf_counter()
    reports = []
    for tracked in track.objects:
        sub = _object_folder(folder, n, tracked.label)
        reports.append(_write_object_track(sub, tracked, input_path, (command, False), {}, time.perf_counter()))
    spec = track.init["spec"]
    head = {
        "input": track.sequence.describe(),
        "init": track.init,
        "config": config_to_dict(track.config),
        "config_hash": config_hash(track.config, input_path, hashed_init(spec, track.labels_file), track.seed),
        "inputs_fingerprint": inputs_fingerprint(input_path, spec, track.labels_file),
        "seed": track.seed,
        "method": track.method,
    }
    report = root_report("track", track.labels, reports, head, command)
    title = f"pfseg {track.method}: {Path(str(input_path)).name} ({n} objects)"
    masks = [t.masks for t in track.objects]
    report["outputs"] = write_label_outputs(folder, track.labels, masks, track.sequence, track.init["key_frames"],
                                            track.config.output.overview_frames, title)  # fmt: skip
    page_into(folder, report, PageInputs(report, overview=folder / "overview.png"), title)
    finish(report, dict(timings, **track.timings), t0, t_write)
    write_json(folder / "report.json", report)
    return Written(report, reports)


def _write_object_track(folder: Path, tracked: Tracked, input_path, placed: tuple, timings: dict, t0: float) -> dict:
    """One object's track outputs in ``folder`` (masks, probabilities, contours, overview, particles); its report.

    ``placed`` is (the command, whether ``folder`` is the output's root): at the root of a one-object
    output the report lists the object in ``labels``; in a labelled output's sub-folder it names its
    ``label``.
    """
    command, root = placed
    t_write = time.perf_counter()
    report = track_report(tracked, input_path, command)
    name = Path(str(input_path)).name
    title = f"pfseg {tracked.method}: {name}"
    report["outputs"] = write_segmentation(folder, tracked.masks, tracked.probability, tracked.sequence,
                                           tracked.keys, tracked.config, title=title)  # fmt: skip
    coefficients = [r.extra.get("illumination") for r in tracked.frames]
    lit = any(c is not None for c in coefficients)
    if lit:
        from .io.plots import write_illumination_plot

        write_illumination_plot(folder / "illumination.png", coefficients, tracked.masks, tracked.masks.shape[1:])
    report["outputs"]["illumination"] = "illumination.png" if lit else None
    if tracked.history is not None:
        tracked.history.save(folder / "particles.npz")
    report["outputs"]["particles"] = "particles.npz" if tracked.history is not None else None
    report["suspect_frames"] = [r.index for r in tracked.frames if r.extra.get("suspect")]
    page = PageInputs(report, tracked.sequence.frames, tracked.masks, folder / "overview.png")
    page_into(folder, report, page, title)
    finish(report, {**timings, **tracked.timings}, t0, t_write)
    report = _placed(report, tracked.label, root, "track", command)
    write_json(folder / "report.json", report)
    return report


def _placed(report: dict, label, root: bool, stage: str, command: str) -> dict:
    """An object's own report as its folder has it: the root's (``labels``) or a sub-folder's (``label``)."""
    if root:
        return root_report(stage, [label], [report], {}, command)
    return {**report, "label": label.as_dict()}


def write_smooth(folder: Path, smoothed: list[Smoothed], loaded, config: Config, smoothed_from: str,
                 command: str, timings: dict, t0: float) -> Written:  # fmt: skip
    """A smooth's outputs (as a track's, without particles) and reports in ``folder``.

    ``loaded`` is the track it smoothed (:class:`~pfseg.inputs.LoadedTrack`:
    each object's track report and masks for its page, the frames);
    ``timings`` so far and the stage's start ``t0``.
    """
    n, sequence = len(smoothed), loaded.sequence
    source = Path(str(sequence.path)).name
    t_write = time.perf_counter()
    reports = []
    for x, s in zip(loaded.objects, smoothed):
        t_obj = time.perf_counter()
        sub = _object_folder(folder, n, x.label)
        own = f"{smoothed_from}/{x.label.folder}" if n > 1 else smoothed_from
        mine = replace(x.config, smoother=config.smoother)  # the object's own config (its K), smoothed as asked
        rep = smooth_report(s, mine, sequence, x.report.get("init"), x.report["method"], own, command)
        title = f"pfseg smooth ({config.smoother.method}): {source if n == 1 else x.label.name}"
        rep["outputs"] = write_segmentation(sub, s.masks, s.probability, sequence, x.key_frames, config, title)
        page_into(sub, rep, PageInputs(rep, sequence.frames, x.masks, sub / "overview.png", x.report, rep), title)
        finish(rep, {**(timings if n == 1 else {}), **s.timings}, t0 if n == 1 else t_obj, t_obj)
        rep = _placed(rep, x.label, n == 1, "smooth", command)
        write_json(sub / "report.json", rep)
        reports.append(rep)
    if n == 1:
        return Written(reports[0], reports)
    head = {"smoothed_from": smoothed_from, "input": sequence.describe(), "init": loaded.report.get("init"),
            "config": config_to_dict(config), "seed": config.smoother.seed, "method": loaded.report.get("method"),
            "smoother": {"method": config.smoother.method, "trajectories": config.smoother.trajectories}}  # fmt: skip
    report = root_report("smooth", loaded.labels, reports, head, command)
    title = f"pfseg smooth ({config.smoother.method}): {source} ({n} objects)"
    keys = union_keys({x.label.name: x.key_frames for x in loaded.objects})
    report["outputs"] = write_label_outputs(folder, loaded.labels, [s.masks for s in smoothed], sequence, keys,
                                            config.output.overview_frames, title)  # fmt: skip
    page_into(folder, report, PageInputs(report, overview=folder / "overview.png"), title)
    finish(report, dict(timings, smooth=sum(s.timings["smooth"] for s in smoothed)), t0, t_write)
    write_json(folder / "report.json", report)
    return Written(report, reports)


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


def write_sysid_files(folder: Path, report: dict) -> dict:
    """``sysid.json`` and its plots in ``folder`` (the shape models' when they were fitted)."""
    from .io.plots import write_k_plot, write_psd_plot, write_shape_models_plot

    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "sysid.json", report)
    write_psd_plot(folder / "psd.png", report)
    write_k_plot(folder / "k_over_time.png", report)
    if report.get("shape_models"):
        write_shape_models_plot(folder / "shape_models.png", report)
    return report


def write_sysid(folder: Path, results: list[Identified], described: dict, command: str, t0: float) -> dict:
    """Each object's sysid (``results``: an :class:`~pfseg.results.Identified` per object) in its folder; the
    root ``sysid.json``."""
    if len(results) == 1:
        one = results[0]
        return write_sysid_files(folder, {**one.report, "labels": [sysid_entry(one.label, one.report, ROOT_FOLDER)]})
    entries = []
    for r in results:
        write_sysid_files(folder / r.label.folder, {**r.report, "label": r.label.as_dict()})
        entries.append(sysid_entry(r.label, r.report, r.label.folder))
    report = {**report_header("sysid", command), "source": described, "labels": entries,
              "timings": {"total": round(time.perf_counter() - t0, 4)}}  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "sysid.json", report)
    return report
