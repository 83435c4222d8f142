"""Library entry points behind the CLI commands: read once, run the stages in memory, write the outputs.

``track``, ``smooth``, ``sysid`` and ``run`` each read their input
(:mod:`pfseg.inputs`), call the stages of :mod:`pfseg.stages` on every object
of the run (one for a single region) and write what they return
(:mod:`pfseg.stage_outputs`) into a temporary folder renamed at the end.
``run`` hands frames, config, particles and masks from stage to stage in
memory; ``smooth`` and ``sysid`` on a folder read them back from the files first.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .config import Config, check, config_to_dict, updated
from .errors import PfsegError
from .init import spec_path
from .inputs import LoadedTrack, TrackOutput, load_track, read_input, read_masks
from .io.html_report import PageInputs
from .io.writers import atomic_output_dir, check_output_dir, write_json
from .labels import read_label_names
from .parallel_compile import SMOOTHER
from .reports import report_header, smooth_summary, sysid_report, sysid_summary, track_summary
from .results import Identified, Track
from .stage_outputs import Written, page_into, write_smooth, write_sysid, write_track
from .stages import smooth_objects, track_sequence

# pfseg run: the K a second pass uses is what sysid measured, within these bounds
AUTO_K_RANGE = (3, 256)


def track(
    input_path,
    init: str,
    out,
    config: Config,
    seed: int = 0,
    point: str | None = None,
    overwrite: bool = False,
    progress_factory=None,
    command: str = "",
    notice=None,
    labels=None,
) -> dict:
    """Segment the region through every frame of ``input_path`` and write the outputs to ``out``.

    Parameters
    ----------
    input_path : str or Path
        Any input :func:`pfseg.io.readers.read_sequence` accepts.
    init : str
        ``--init`` spec (mask image, label volume, circle:X,Y,R, box:X0,Y0,X1,Y1, auto).
    out : str or Path
        Output folder; written atomically.
    config : Config
    seed : int
        Seed of the one ``numpy.random.Generator`` every random draw comes from.
    progress_factory : callable(total) -> context manager with ``update(n)``, optional
    notice : callable(str), optional
        Told when the kernels are being compiled (a first run).
    labels : str or Path, optional
        ``--labels``: names (and colours) of the objects of a labelled ``init``
        (:func:`pfseg.labels.read_label_names`).

    Returns
    -------
    dict
        The report also written to ``out/report.json``.
    """
    out = Path(out)
    check_output_dir(out, overwrite, (input_path, spec_path(init), labels))  # fail before the slow part
    names = None if labels is None else read_label_names(labels)
    check(config, "track")
    t0 = time.perf_counter()
    sequence = read_input(input_path, config)
    timings = {"read": time.perf_counter() - t0}
    tracked = track_sequence(sequence, init, config, seed, point, progress_factory, notice, names=names)
    tracked.labels_file = None if labels is None else str(labels)
    with atomic_output_dir(out, overwrite) as tmp:
        return write_track(tmp, tracked, input_path, command, timings, t0).report


def smooth(
    track_out,
    out,
    trajectories: int | None = None,
    seed: int | None = None,
    method: str | None = None,
    overwrite: bool = False,
    command: str = "",
    moves: int | None = None,
    halfway_pull: float | None = None,
) -> dict:
    """Smooth what ``pfseg track`` wrote to ``track_out`` and write the same output layout to ``out``.

    The forward particles, weights and transition model come from
    ``track_out/particles.npz``; the frames are read again from the input
    the track recorded (for the overview and the mask volume's geometry).
    ``trajectories``, ``seed``, ``method``, ``moves`` and ``halfway_pull``
    override the ``smoother`` section of the track's resolved config.

    Returns
    -------
    dict
        The report also written to ``out/report.json``: per frame the
        smoothed area, how many distinct particles the draws hold, and the
        Dice between the tracked and the smoothed mask.
    """
    track_out, out = Path(track_out), Path(out)
    check_output_dir(out, overwrite, (track_out,))
    t0 = time.perf_counter()
    loaded = load_track(track_out)
    keep = (track_out, loaded.sequence.path)
    check_output_dir(out, overwrite, keep)  # the input the track read too, before the slow part
    config = updated(
        loaded.config, "smoother", trajectories=trajectories, seed=seed, method=method, moves=moves,
        halfway_pull=halfway_pull,
    )  # fmt: skip
    check(config, "smooth")
    timings = {"read": time.perf_counter() - t0}
    with atomic_output_dir(out, overwrite, keep) as tmp:
        return smooth_into(tmp, loaded, config, str(track_out.resolve()), command, timings, t0)[0].report


def smooth_into(folder: Path, loaded: LoadedTrack, config: Config, smoothed_from: str, command: str,
                timings: dict, t0: float) -> tuple:  # fmt: skip
    """Smooth every object of ``loaded`` (:func:`~pfseg.stages.smooth_objects`) into ``folder``.

    Returns
    -------
    (Written, list of Smoothed)
    """
    smoothed = smooth_objects(loaded.objects, config.smoother, loaded.sequence.frames, config)
    return write_smooth(folder, smoothed, loaded, config, smoothed_from, command, timings, t0), smoothed


def identify_masks(masks, described: dict, command: str = "", **options) -> dict:
    """:func:`pfseg.sysid.identify` on ``masks`` (T, M, N) and its report; PfsegError on what it cannot use."""
    from .sysid import identify
    from .sysid.analysis import in_input_frames

    t0 = time.perf_counter()
    masks = np.asarray(masks, bool)
    seen = np.flatnonzero(masks.any(axis=(1, 2)))
    # the empty frames before and after the object (beyond the outlines where it ended) are not measured
    first, last = (int(seen[0]), int(seen[-1])) if len(seen) else (0, len(masks) - 1)
    try:
        result = identify(masks[first : last + 1], **options)
    except ValueError as exc:
        raise PfsegError(f"{described.get('path')!r}: {exc}") from None
    if (first, last) != (0, len(masks) - 1):
        result = in_input_frames(result, first, len(masks))
        result["measured_frames"] = [first, last]
    report = sysid_report(result, described, command)
    report["timings"] = {"total": round(time.perf_counter() - t0, 4)}
    return report


def sysid(
    source,
    out,
    residual=0.05,
    points=None,
    signal="normal",
    max_order=3,
    window=None,
    segments=1,
    overwrite=False,
    command: str = "",
    model: str = "both",
) -> dict:
    """Effective dimension and dynamics of the deformation in ``source``; writes sysid.json and its plots.

    ``source`` is a ``track``/``smooth`` output folder (every object of it,
    each in its own folder of ``out`` when there are several) or a folder of
    mask images (one object per frame; the largest component is used).
    """
    source, out = Path(source), Path(out)
    check_output_dir(out, overwrite, (source,))
    t0 = time.perf_counter()
    options = {
        "residual": residual, "M": points, "signal": signal, "max_order": max_order, "window": window, "model": model,
    }  # fmt: skip
    results = []
    objects = read_masks(source)
    for label, masks, described in objects:
        report = identify_masks(masks, described, command, segments=segments, **options)
        if len(objects) == 1:  # one object: the command's time, reading included; several: each its own
            report["timings"] = {"total": round(time.perf_counter() - t0, 4)}
        results.append(Identified(label, report))
    with atomic_output_dir(out, overwrite) as tmp:
        return write_sysid(tmp, results, {"path": str(source), "kind": "labelled output"}, command, t0)


def _check_run(config: Config, spec) -> None:
    if not spec:
        raise PfsegError("pfseg run needs the first contour: give --init SPEC or pipeline.init in the config")
    check(config, "run")


def _stage_folder(tmp: Path, name: str) -> Path:
    folder = tmp / name
    folder.mkdir(parents=True)
    return folder


def run(
    input_path,
    out,
    config: Config,
    init: str | None = None,
    seed: int = 0,
    overwrite: bool = False,
    progress_factory=None,
    command: str = "",
    notice=None,
    labels=None,
) -> dict:
    """The whole pipeline into ``out``: track, then smooth and sysid as ``config.pipeline`` says.

    The input is read once; each stage gets the last one's result in memory
    and writes its usual outputs to ``out/<stage>/``; ``out/report.json``
    summarises them.  ``tracker.K: auto`` tracks a first pass with
    ``pipeline.first_pass_K``, measures each object's K on it with sysid, and
    tracks again with those.  The whole of ``out`` is written atomically.
    """
    out = Path(out)
    pc = config.pipeline
    spec = init or pc.init
    check_output_dir(out, overwrite, (input_path, spec_path(spec), labels))
    _check_run(config, spec)
    t0 = time.perf_counter()
    names = None if labels is None else read_label_names(labels)
    stages, timings = {}, {}
    t = time.perf_counter()
    sequence = read_input(input_path, config)
    timings["read"] = round(time.perf_counter() - t, 4)
    labels_file = None if labels is None else str(labels)

    with atomic_output_dir(out, overwrite) as tmp:

        def track_stage(name, cfg, k_of=None):
            t = time.perf_counter()
            # a run that smooths compiles the smoother's kernels with the tracker's on a first run
            also = (SMOOTHER,) if pc.smooth else ()
            track = track_sequence(sequence, spec, cfg, seed, None, progress_factory, notice, names, k_of, also)
            track.labels_file = labels_file
            written = write_track(_stage_folder(tmp, name), track, input_path, command, {"read": 0.0}, t)
            timings[name.replace("/", "_")] = round(time.perf_counter() - t, 4)
            return track, written

        used, k_of = config, None
        if config.tracker.K == "auto":
            used, k_of, stages["first_pass"] = _first_pass(tmp, out, config, track_stage, timings)
        track, rt = track_stage("track", used, k_of)
        stages["track"] = track_summary(rt.report, track)
        masks, rs, ry, shown = [t.masks for t in track.objects], None, None, "track"
        if pc.smooth:
            t = time.perf_counter()
            smoothed, rs = _smooth_stage(tmp, out, track, rt, used, command)
            timings["smooth"] = round(time.perf_counter() - t, 4)
            stages["smooth"] = smooth_summary(rs.report, smoothed)
            shown = "smooth"
            if pc.sysid_source == "smooth":
                masks = [s.masks for s in smoothed]
        if pc.sysid:
            t = time.perf_counter()
            ry = _sysid_stage(tmp / "sysid", out / pc.sysid_source, track, masks, pc.residual, command)
            timings["sysid"] = round(time.perf_counter() - t, 4)
            stages["sysid"] = sysid_summary(ry, pc.sysid_source)
        timings["total"] = round(time.perf_counter() - t0, 4)
        report = {
            **report_header("run", command), "input": rt.report["input"], "init": rt.report["init"], "seed": seed,
            "config": config_to_dict(config), "labels": rt.report["labels"], "label_outputs": shown,
            "suspect_frames": rt.report["suspect_frames"], "frames": rt.report["frames"], "stages": stages,
            "timings": timings,
        }  # fmt: skip
        _run_page(tmp, report, track, (rt, rs, ry), Path(str(input_path)).name)
        write_json(tmp / "report.json", report)
    return report


def _run_page(tmp: Path, report: dict, track: Track, written: tuple, name: str) -> None:
    """``report.html`` of a run: one object's per-frame plots and suspect frames, or several objects' table.

    ``written`` holds the track's Written and the smooth's (or None) and the sysid report (or None).
    """
    rt, rs, ry = written
    shown = report["label_outputs"]
    overview = tmp / shown / "overview.png"
    n = len(track.objects)
    if n == 1:
        tracked = track.objects[0]
        smooth = None if rs is None else rs.report
        page = PageInputs(report, track.sequence.frames, tracked.masks, overview, rt.report, smooth, ry)
    else:  # each object links its own pages
        page = PageInputs(report, overview=overview, root=tmp, links=shown)
    page_into(tmp, report, page, f"pfseg run: {name}" + (f" ({n} objects)" if n > 1 else ""))


def _sysid_stage(folder: Path, source: Path, track: Track, masks: list, residual: float, command: str) -> dict:
    """pfseg run's sysid stage on each object's track or smooth masks (``source`` their folder), into ``folder``."""
    t0 = time.perf_counter()
    results = []
    for tracked, m in zip(track.objects, masks):
        where = source if len(track.objects) == 1 else source / tracked.label.folder
        described = {"path": str(where), "kind": f"{source.name} output", "frames": len(m)}
        results.append(Identified(tracked.label, identify_masks(m, described, command, residual=residual)))
    return write_sysid(folder, results, {"path": str(source), "kind": f"{source.name} output"}, command, t0)


def _first_pass(tmp: Path, out: Path, config: Config, track_stage, timings: dict):
    """``tracker.K: auto``: a pass with ``pipeline.first_pass_K``, sysid on each object's masks of it.

    Returns the config with the first object's K, ``{label value: K}`` of every object and the stage's summary.
    """
    pc = config.pipeline
    first = replace(config, tracker=replace(config.tracker, K=pc.first_pass_K))
    t1, _ = track_stage("first_pass/track", first)
    t = time.perf_counter()
    source = out / "first_pass" / "track"
    results = []
    for tracked in t1.objects:
        where = source if len(t1.objects) == 1 else source / tracked.label.folder
        described = {"path": str(where), "kind": "track output", "frames": len(tracked.frames)}
        results.append(Identified(tracked.label, identify_masks(tracked.masks, described, residual=pc.residual)))
    timings["first_pass_sysid"] = round(time.perf_counter() - t, 4)
    write_sysid(tmp / "first_pass" / "sysid", results, {"path": str(source), "kind": "track output"}, "", t)
    ks = {r.label.value: int(min(max(r.report["K"], AUTO_K_RANGE[0]), AUTO_K_RANGE[1])) for r in results}
    entries = [{**r.label.as_dict(), "K_measured": r.report["K"], "K_used": ks[r.label.value],
                "f_min": r.report["f_min"]} for r in results]  # fmt: skip
    one = entries[0] if len(entries) == 1 else {}
    summary = {
        "K_tracked": pc.first_pass_K,
        "K_measured": one.get("K_measured"),
        "K_used": one.get("K_used"),
        "f_min": one.get("f_min"),
        "frames": len(t1.objects[0].frames),
        "labels": entries,
        "outputs": "first_pass/",
    }
    k_first = ks[results[0].label.value]
    return replace(config, tracker=replace(config.tracker, K=k_first)), ks, summary


def _smooth_stage(tmp: Path, out: Path, track: Track, rt: Written, config: Config, command: str):
    """pfseg run's smooth stage from the track in memory (``rt`` as it was written); (each Smoothed, Written)."""
    t0 = time.perf_counter()
    objects = [TrackOutput(rep, t.history, t.config, t.masks, t.key_frames, t.label)
               for t, rep in zip(track.objects, rt.objects)]  # fmt: skip
    loaded = LoadedTrack(rt.report, objects, track.sequence, out / "track")
    written, smoothed = smooth_into(_stage_folder(tmp, "smooth"), loaded, config, str((out / "track").resolve()),
                                    command, {"read": 0.0}, t0)  # fmt: skip
    return smoothed, written
