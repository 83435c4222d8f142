"""Library entry points behind the CLI commands: read once, run the stages in memory, write the outputs.

``track``, ``smooth``, ``sysid`` and ``run`` each read their input, call the
stages of :mod:`pfseg.stages` and write what they return into a temporary
folder renamed at the end.  ``run`` hands frames, config, particles and
masks from stage to stage as objects; ``smooth`` and ``sysid`` on a folder
rebuild their inputs from the files first (:func:`pfseg.stages.load_track_output`,
:func:`read_mask_folder`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .config import Config, config_to_dict, updated
from .errors import PfsegError
from .init import several_objects, spec_path
from .io.html_report import PageInputs, write_html_report
from .io.overview import write_overview
from .io.readers import Sequence, read_sequence
from .io.writers import (
    atomic_output_dir,
    check_output_dir,
    write_contours,
    write_json,
    write_mask_volume,
    write_masks,
)
from .labels import read_label_names
from .reports import (
    report_header,
    smooth_report,
    smooth_summary,
    sysid_report,
    sysid_summary,
    track_report,
    track_summary,
)
from .stages import Smoothed, Tracked, load_track_output, smooth_tracked, track_sequence
from .tracking.frame_terms import rebuildable

# pfseg run: the K a second pass uses is what sysid measured, within these bounds
AUTO_K_RANGE = (3, 256)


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


def _finish(report: dict, timings: dict, t0: float, t_write: float) -> None:
    timings["write"] = time.perf_counter() - t_write
    timings["total"] = time.perf_counter() - t0
    report["timings"] = {k: round(v, 4) if isinstance(v, float) else v for k, v in timings.items()}


def _page(folder: Path, report: dict, page: PageInputs, title: str) -> None:
    """``report.html`` into ``folder``, named in ``report``'s outputs; a page that fails is a warning."""
    failed = write_html_report(folder / "report.html", page, title)
    report.setdefault("outputs", {})["report_html"] = None if failed else "report.html"
    if failed:
        report.setdefault("warnings", []).append(failed)


def write_track(folder: Path, tracked: Tracked, input_path, command: str, timings: dict, t0: float) -> dict:
    """A track's outputs and report in ``folder`` (masks, probabilities, contours, overview, particles); its report."""
    t_write = time.perf_counter()
    report = track_report(tracked, input_path, command)
    name = Path(str(input_path)).name
    report["outputs"] = write_segmentation(
        folder,
        tracked.masks,
        tracked.probability,
        tracked.sequence,
        tracked.keys,
        tracked.config,
        title=f"pfseg {tracked.method}: {name}",
    )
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
    _page(folder, report, page, f"pfseg {tracked.method}: {name}")
    _finish(report, {**timings, **tracked.timings}, t0, t_write)
    write_json(folder / "report.json", report)
    return report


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
    if config.tracker.K == "auto":
        raise PfsegError(
            "tracker.K: auto is for pfseg run (a first pass, sysid, then a second pass); give a number for pfseg track"
        )
    t0 = time.perf_counter()
    sequence = read_input(input_path, config)
    timings = {"read": time.perf_counter() - t0}
    tracked = track_sequence(sequence, init, config, seed, point, progress_factory, notice, names=names)
    with atomic_output_dir(out, overwrite) as tmp:
        if not isinstance(tracked, Tracked):  # several objects (pfseg.objects)
            from .objects_io import write_labelled_track

            tracked.labels_file = None if labels is None else str(labels)
            return write_labelled_track(tmp, tracked, input_path, command, timings, t0)
        return write_track(tmp, tracked, input_path, command, timings, t0)


def write_smooth(folder: Path, smoothed: Smoothed, config: Config, sequence, keys, report: dict, title: str,
                 timings: dict, t0: float, tracked: tuple) -> dict:  # fmt: skip
    """A smooth's outputs (as a track's, without particles) and ``report`` in ``folder``; returns the report.

    ``timings`` so far and the stage's start ``t0``: the write and the total are added once the outputs are
    written; ``tracked`` is the track's (report, masks): its page shows the track's confidence, ESS and
    suspect frames.
    """
    t_write = time.perf_counter()
    report["outputs"] = write_segmentation(
        folder, smoothed.masks, smoothed.probability, sequence, keys, config, title=title
    )
    page = PageInputs(report, sequence.frames, tracked[1], folder / "overview.png", tracked[0], report)
    _page(folder, report, page, title)
    _finish(report, {**timings, **smoothed.timings}, t0, t_write)
    write_json(folder / "report.json", report)
    return report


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
    from .objects_io import is_labelled, smooth_labelled

    if is_labelled(track_out):  # several objects: each smoothed, kept disjoint
        overrides = {
            "trajectories": trajectories, "seed": seed, "method": method, "moves": moves, "halfway_pull": halfway_pull,
        }  # fmt: skip
        return smooth_labelled(track_out, out, overrides, overwrite, command)
    t0 = time.perf_counter()
    loaded = load_track_output(track_out)
    keep = (track_out, loaded.sequence.path)
    check_output_dir(out, overwrite, keep)  # the input the track read too, before the slow part
    config = updated(
        loaded.config, "smoother", trajectories=trajectories, seed=seed, method=method, moves=moves,
        halfway_pull=halfway_pull,
    )  # fmt: skip
    timings = {"read": time.perf_counter() - t0}
    smoothed = smooth_tracked(
        loaded.history, loaded.masks, loaded.key_frames, config.smoother, loaded.sequence.frames, config, loaded.bridged
    )
    source = Path(str(loaded.sequence.path)).name
    report = smooth_report(
        smoothed, config, loaded.sequence, loaded.report.get("init"), loaded.report["method"],
        str(track_out.resolve()), command,
    )  # fmt: skip
    with atomic_output_dir(out, overwrite, keep) as tmp:
        title = f"pfseg smooth ({config.smoother.method}): {source}"
        return write_smooth(
            tmp, smoothed, config, loaded.sequence, loaded.key_frames, report, title, timings, t0,
            (loaded.report, loaded.masks),
        )  # fmt: skip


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


def write_sysid(folder: Path, report: dict) -> dict:
    """``sysid.json`` and its plots in ``folder`` (the shape models' when they were fitted)."""
    from .io.plots import write_k_plot, write_psd_plot, write_shape_models_plot

    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "sysid.json", report)
    write_psd_plot(folder / "psd.png", report)
    write_k_plot(folder / "k_over_time.png", report)
    if report.get("shape_models"):
        write_shape_models_plot(folder / "shape_models.png", report)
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

    ``source`` is a ``track``/``smooth`` output folder or a folder of mask
    images (one object per frame; the largest component is used).
    """
    from .io.outputs import read_mask_folder

    source, out = Path(source), Path(out)
    check_output_dir(out, overwrite, (source,))
    t0 = time.perf_counter()
    options = {
        "residual": residual, "M": points, "signal": signal, "max_order": max_order, "window": window, "model": model,
    }  # fmt: skip
    from .objects_io import is_labelled, sysid_labelled

    if is_labelled(source):  # several objects: one result each
        return sysid_labelled(source, out, options, segments, overwrite, command)
    masks, described = read_mask_folder(source)
    report = identify_masks(masks, described, command, segments=segments, **options)
    report["timings"] = {"total": round(time.perf_counter() - t0, 4)}
    with atomic_output_dir(out, overwrite) as tmp:
        return write_sysid(tmp, report)


def _check_run(config: Config, spec) -> None:
    pc = config.pipeline
    if not spec:
        raise PfsegError("pfseg run needs the first contour: give --init SPEC or pipeline.init in the config")
    if pc.smooth and config.tracker.method == "single":
        raise PfsegError(
            "pipeline.smooth: true needs a particle method, but tracker.method is single; "
            "set pipeline.smooth: false or pick deform_pfmt, affine_pfmt or condensation"
        )
    if pc.sysid and pc.sysid_source == "smooth" and not pc.smooth:
        raise PfsegError("pipeline.sysid_source: smooth needs pipeline.smooth: true (or set sysid_source: track)")
    if pc.smooth and config.smoother.moves > 0 and rebuildable(config) is not None:
        raise PfsegError(
            f"smoother.moves re-evaluates the image, which it cannot under {rebuildable(config)}; "
            "set smoother.moves: 0 (or pipeline.smooth: false)"
        )
    if config.tracker.K == "auto" and (config.tracker.method != "deform_pfmt" or not pc.sysid):
        raise PfsegError("tracker.K: auto needs tracker.method: deform_pfmt and pipeline.sysid: true")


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
    ``pipeline.first_pass_K``, measures K on it with sysid, and tracks again
    with that K.  The whole of ``out`` is written atomically.
    """
    out = Path(out)
    pc = config.pipeline
    spec = init or pc.init
    check_output_dir(out, overwrite, (input_path, spec_path(spec), labels))
    _check_run(config, spec)
    t0 = time.perf_counter()
    stages, timings = {}, {}

    def timed(name, fn, *args, **kwargs):
        t = time.perf_counter()
        result = fn(*args, **kwargs)
        timings[name] = round(time.perf_counter() - t, 4)
        return result

    names = None if labels is None else read_label_names(labels)
    sequence = timed("read", read_input, input_path, config)
    if several_objects(spec, config.init.labels):
        from .objects_io import run_labelled

        return run_labelled(sequence, input_path, out, config, spec, seed, overwrite, progress_factory,
                            command, notice, (names, labels), timings, t0)  # fmt: skip
    with atomic_output_dir(out, overwrite) as tmp:

        def track_stage(name, cfg):
            t = time.perf_counter()
            tracked = track_sequence(sequence, spec, cfg, seed=seed, progress_factory=progress_factory, notice=notice)
            report = write_track(_stage_folder(tmp, name), tracked, input_path, command, {"read": 0.0}, t)
            timings[name.replace("/", "_")] = round(time.perf_counter() - t, 4)
            return tracked, report

        used = config
        if config.tracker.K == "auto":
            used, stages["first_pass"] = _first_pass(tmp, out, config, track_stage, timed)
        tracked, rt = track_stage("track", used)
        stages["track"] = track_summary(rt, used)
        sysid_masks, rs, ry, shown = tracked.masks, None, None, "track"
        if pc.smooth:
            smoothed, rs = timed("smooth", _smooth_stage, tmp, out, tracked, used, command, rt)
            stages["smooth"] = smooth_summary(smoothed)
            shown = "smooth"
            if pc.sysid_source == "smooth":
                sysid_masks = smoothed.masks
        if pc.sysid:
            ry = timed("sysid", _sysid_stage, tmp, out, sysid_masks, pc, command)
            stages["sysid"] = sysid_summary(ry, pc.sysid_source)
        timings["total"] = round(time.perf_counter() - t0, 4)
        report = {
            **report_header("run", command),
            "input": rt["input"],
            "init": rt["init"],
            "seed": seed,
            "config": config_to_dict(config),
            "stages": stages,
            "timings": timings,
        }
        page = PageInputs(report, sequence.frames, tracked.masks, tmp / shown / "overview.png", rt, rs, ry)
        _page(tmp, report, page, f"pfseg run: {Path(str(input_path)).name}")
        write_json(tmp / "report.json", report)
    return report


def _sysid_stage(tmp: Path, out: Path, masks, pc, command: str) -> dict:
    """pfseg run's sysid stage on the track's or the smooth's masks, written to ``tmp/sysid``; its report."""
    name = "smooth" if pc.sysid_source == "smooth" else "track"
    described = {"path": str(out / name), "kind": f"{name} output", "frames": len(masks)}
    return write_sysid(tmp / "sysid", identify_masks(masks, described, command, residual=pc.residual))


def _first_pass(tmp: Path, out: Path, config: Config, track_stage, timed):
    """``tracker.K: auto``: a pass with ``pipeline.first_pass_K``, sysid on it; (config with the K found, summary)."""
    pc = config.pipeline
    first = replace(config, tracker=replace(config.tracker, K=pc.first_pass_K))
    t1, _ = track_stage("first_pass/track", first)
    described = {"path": str(out / "first_pass" / "track"), "kind": "track output", "frames": len(t1.frames)}
    s1 = timed("first_pass_sysid", identify_masks, t1.masks, described, residual=pc.residual)
    write_sysid(tmp / "first_pass" / "sysid", s1)
    K = int(min(max(s1["K"], AUTO_K_RANGE[0]), AUTO_K_RANGE[1]))
    summary = {
        "K_tracked": pc.first_pass_K,
        "K_measured": s1["K"],
        "K_used": K,
        "f_min": s1["f_min"],
        "frames": len(t1.frames),
        "outputs": "first_pass/",
    }
    return replace(config, tracker=replace(config.tracker, K=K)), summary


def _smooth_stage(tmp: Path, out: Path, tracked: Tracked, config: Config, command: str, rt: dict):
    """pfseg run's smooth stage from the track in memory (``rt`` its report); (Smoothed, the smooth's report)."""
    t0 = time.perf_counter()
    keys = tracked.init["key_frames"]
    smoothed = smooth_tracked(
        tracked.history, tracked.masks, keys, config.smoother, tracked.sequence.frames, config, tracked.bridged
    )
    smoothed_from = str((out / "track").resolve())
    report = smooth_report(smoothed, config, tracked.sequence, tracked.init, tracked.method, smoothed_from, command)
    title = f"pfseg smooth ({config.smoother.method}): {Path(str(tracked.sequence.path)).name}"
    folder = _stage_folder(tmp, "smooth")
    keys = tracked.init["key_frames"]
    write_smooth(
        folder, smoothed, config, tracked.sequence, keys, report, title, {"read": 0.0}, t0, (rt, tracked.masks)
    )
    return smoothed, report
