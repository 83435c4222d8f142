"""Library entry points behind the CLI commands: read -> config -> init -> track -> write."""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .config import Config, config_to_dict
from .errors import PfsegError
from .init import initial_masks
from .io.overview import write_overview
from .io.readers import AXES, read_sequence
from .io.writers import (
    REPORT_SCHEMA_VERSION,
    atomic_output_dir,
    check_output_dir,
    contours_document,
    write_json,
    write_mask_volume,
    write_masks,
)
from .tracking import TRACKERS, assess, run_schedule, warm_up


def components(mask) -> int:
    """Number of 4-connected regions of a mask: a contour that split into two shows here."""
    from scipy import ndimage

    return int(ndimage.label(mask)[1])


def frame_report(result, geometry) -> dict:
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


def config_hash(config: Config, input_path, init, seed) -> str:
    """What makes a track what it is: the resolved config, the input, the init spec and the seed (16 hex digits)."""
    import hashlib
    import json

    doc = {"config": config_to_dict(config), "input": str(Path(str(input_path)).resolve()), "init": init, "seed": seed}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def write_segmentation(folder: Path, masks, probability, sequence, keys, config: Config, title: str) -> dict:
    """The outputs ``track`` and ``smooth`` share, written into ``folder``; returns the report's ``outputs``."""
    write_masks(folder, masks)
    if probability is not None:
        write_masks(folder, probability, folder_name="probability", binary=False)
    volume_name = write_mask_volume(folder, masks, sequence.geometry)
    write_json(folder / "contours.json", contours_document(masks, sequence.geometry, config.output.contour_points))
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


def lost_frames(masks) -> list:
    return [int(t) for t in np.flatnonzero(~np.asarray(masks).any(axis=(1, 2)))]


def lost_frames_note(masks):
    """A warning naming the frames whose mask is empty (the object left the image or shrank away), or None."""
    lost = lost_frames(masks)
    if not lost:
        return None
    shown = ", ".join(str(t) for t in lost[:20]) + (", ..." if len(lost) > 20 else "")
    return f"region lost (empty mask) in {len(lost)} frame(s): {shown}"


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

    Returns
    -------
    dict
        The report also written to ``out/report.json``.
    """
    out = Path(out)
    check_output_dir(out, overwrite)  # fail before the slow part
    if config.tracker.K == "auto":
        raise PfsegError(
            "tracker.K: auto is for pfseg run (a first pass, sysid, then a second pass); give a number for pfseg track"
        )
    timings = {}
    t0 = time.perf_counter()
    inp = config.input
    sequence = read_sequence(
        input_path, axis=inp.axis, series=inp.series, window=inp.window, percentiles=inp.percentiles, nan=inp.nan
    )
    timings["read"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    keys = initial_masks(
        init, sequence, point=point, auto_iterations=config.init.auto_iterations, min_area=config.init.min_area
    )
    timings["init"] = time.perf_counter() - t1

    tracker_cls = TRACKERS[config.tracker.method]
    # numba compiles on a first run (later runs load its cache): timed apart from tracking
    timings["compile"] = warm_up(tracker_cls, config)
    rng = np.random.default_rng(seed)
    tracker = tracker_cls(config, rng)
    t2 = time.perf_counter()
    try:
        if progress_factory is None:
            result = run_schedule(tracker, sequence.frames, keys)
        else:
            with progress_factory(len(sequence)) as bar:
                result = run_schedule(tracker, sequence.frames, keys, progress=bar.update)
    finally:
        getattr(tracker, "close", lambda: None)()
    timings["track"] = time.perf_counter() - t2
    timer = getattr(tracker, "timer", None)
    if timer is not None:
        timings["track_phases"] = {k: round(v, 4) for k, v in timer.seconds.items()}
    assess(result.frames, getattr(tracker, "n", 1))

    masks = result.masks
    lost_note = lost_frames_note(masks)

    t3 = time.perf_counter()
    report = {
        "schema_version": REPORT_SCHEMA_VERSION,
        "pfseg_version": __version__,
        "stage": "track",
        "command": command,
        "python": platform.python_version(),
        "platform": sys.platform,
        "input": sequence.describe(),
        "init": {"spec": init, "point": point, "key_frames": sorted(int(k) for k in keys)},
        "config": config_to_dict(config),
        "config_hash": config_hash(config, input_path, init, seed),
        "seed": seed,
        "method": tracker.name,
        "status": "lost" if lost_note else "complete",
        "lost_frames": lost_frames(masks),
        "warnings": [lost_note] if lost_note else [],
        "frames": [frame_report(r, sequence.geometry) for r in result.frames],
    }
    with atomic_output_dir(out, overwrite) as tmp:
        probability = [r.probability for r in result.frames] if config.output.probability else None
        report["outputs"] = write_segmentation(
            tmp, masks, probability, sequence, keys, config, title=f"pfseg {tracker.name}: {Path(str(input_path)).name}"
        )
        history = getattr(tracker, "history", None)
        if history is not None:
            history.save(tmp / "particles.npz")
        report["outputs"]["particles"] = "particles.npz" if history is not None else None
        timings["write"] = time.perf_counter() - t3
        timings["total"] = time.perf_counter() - t0
        report["suspect_frames"] = [r.index for r in result.frames if r.extra.get("suspect")]
        report["timings"] = {k: round(v, 4) if isinstance(v, float) else v for k, v in timings.items()}
        write_json(tmp / "report.json", report)
    return report


def _track_output(track_out: Path):
    """The report and particle history of a ``pfseg track`` output folder, or a PfsegError saying what is wrong."""
    import json

    from .smc import ParticleHistory

    report_path = track_out / "report.json"
    if not track_out.is_dir() or not report_path.is_file():
        raise PfsegError(
            f"{str(track_out)!r} is not a pfseg track output (no report.json); give the folder `pfseg track -o` wrote"
        )
    try:
        report = json.loads(report_path.read_text())
        particles = (report.get("outputs") or {}).get("particles")
        method = report["method"]
    except (ValueError, KeyError, AttributeError) as exc:
        raise PfsegError(f"{str(report_path)!r} is not a pfseg track report ({exc})") from None
    if report.get("stage", "track") != "track":
        raise PfsegError(f"{str(track_out)!r} is a {report['stage']} output; smooth the track output it came from")
    if not particles or not (track_out / particles).is_file():
        raise PfsegError(
            f"{str(track_out)!r} holds no particle history: it was tracked with {method!r}; "
            "track with a particle method (deform_pfmt, affine_pfmt, condensation) to smooth"
        )
    try:
        history = ParticleHistory.load(track_out / particles)
    except (OSError, ValueError, KeyError) as exc:
        raise PfsegError(f"cannot read {str(track_out / particles)!r}: {exc}") from None
    if not history.model.get("keys"):
        raise PfsegError(
            f"{str(track_out / particles)!r} holds no transition model (written by an older "
            "pfseg); track again to smooth"
        )
    return report, history


def _tracked_masks(track_out: Path, n_frames: int, shape):
    from skimage import io as skio

    masks = np.zeros((n_frames, *shape), dtype=bool)
    for t in range(n_frames):
        path = track_out / "masks" / f"{t:04d}.png"
        if not path.is_file():
            raise PfsegError(f"{str(path)!r} is missing: the track output is incomplete; track again")
        masks[t] = skio.imread(path) > 0
    return masks


def smooth(
    track_out,
    out,
    trajectories: int | None = None,
    seed: int | None = None,
    method: str | None = None,
    overwrite: bool = False,
    command: str = "",
) -> dict:
    """Smooth what ``pfseg track`` wrote to ``track_out`` and write the same output layout to ``out``.

    The forward particles, weights and transition model come from
    ``track_out/particles.npz``; the frames are read again from the input
    the track recorded (for the overview and the mask volume's geometry).
    ``trajectories``, ``seed`` and ``method`` override the ``smoother``
    section of the track's resolved config.

    Returns
    -------
    dict
        The report also written to ``out/report.json``: per frame the
        smoothed area, how many distinct particles the draws hold, and the
        Dice between the tracked and the smoothed mask.
    """
    from .config import config_from_dict
    from .smoothing import smooth_history

    track_out, out = Path(track_out), Path(out)
    check_output_dir(out, overwrite)
    t0 = time.perf_counter()
    report_in, history = _track_output(track_out)
    data = config_to_dict(config_from_dict(report_in.get("config")))
    data["smoother"].update(
        {k: v for k, v in (("trajectories", trajectories), ("seed", seed), ("method", method)) if v is not None}
    )
    config = config_from_dict(data)  # validates the overrides like any config
    recorded = report_in.get("input") or {}
    source = recorded.get("absolute_path") or recorded.get("path")
    if not source or not Path(source).exists():
        raise PfsegError(
            f"the input frames of {str(track_out)!r} are gone: {source!r} does not exist; "
            "put them back where they were tracked from"
        )
    inp = config.input
    sequence = read_sequence(
        source, axis=inp.axis, series=inp.series, window=inp.window, percentiles=inp.percentiles, nan=inp.nan
    )
    if list(sequence.frames.shape[1:]) != list(recorded.get("frame_shape", sequence.frames.shape[1:])) or len(
        sequence
    ) != recorded.get("n_frames", len(sequence)):
        raise PfsegError(
            f"the input {source!r} changed since it was tracked ({len(sequence)} frames of "
            f"{list(sequence.frames.shape[1:])}, tracked {recorded.get('n_frames')} of "
            f"{recorded.get('frame_shape')}); track it again"
        )
    tracked = _tracked_masks(track_out, len(sequence), sequence.frames.shape[1:])
    keys = [int(k) for k in (report_in.get("init") or {}).get("key_frames", [])]
    timings = {"read": time.perf_counter() - t0}

    t1 = time.perf_counter()
    result = smooth_history(
        history,
        sequence.frames.shape[1:],
        {k: tracked[k] for k in keys},
        trajectories=config.smoother.trajectories,
        method=config.smoother.method,
        rng=np.random.default_rng(config.smoother.seed),
    )
    timings["smooth"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    frames = []
    for t, info in enumerate(result.frames):
        a, b = tracked[t], result.masks[t]
        total = a.sum() + b.sum()
        change = 1.0 if total == 0 else 2.0 * (a & b).sum() / total
        frames.append(
            {
                "index": t,
                "key": bool(info["key"]) if info else False,
                "area_px": int(b.sum()),
                "tracked_area_px": int(a.sum()),
                "dice_tracked_vs_smoothed": round(float(change), 6),
                "distinct_particles": info["distinct"] if info else 0,
            }
        )
    report = {
        "schema_version": REPORT_SCHEMA_VERSION,
        "pfseg_version": __version__,
        "stage": "smooth",
        "command": command,
        "python": platform.python_version(),
        "platform": sys.platform,
        "smoothed_from": str(track_out.resolve()),
        "input": sequence.describe(),
        "init": report_in.get("init"),
        "config": config_to_dict(config),
        "seed": config.smoother.seed,
        "method": report_in["method"],
        "smoother": {"method": config.smoother.method, "trajectories": config.smoother.trajectories},
        "warnings": [w for w in [lost_frames_note(result.masks)] if w],
        "frames": frames,
        "mean_dice_tracked_vs_smoothed": round(float(np.mean([f["dice_tracked_vs_smoothed"] for f in frames])), 6),
    }
    with atomic_output_dir(out, overwrite) as tmp:
        report["outputs"] = write_segmentation(
            tmp,
            result.masks,
            result.probability,
            sequence,
            keys,
            config,
            title=f"pfseg smooth ({config.smoother.method}): {Path(str(source)).name}",
        )
        timings["write"] = time.perf_counter() - t2
        timings["total"] = time.perf_counter() - t0
        report["timings"] = {k: round(v, 4) for k, v in timings.items()}
        write_json(tmp / "report.json", report)
    return report


def _mask_sequence(source: Path):
    """Masks of a track/smooth output (its masks/) or of a folder of mask images, and what was read."""
    from .io.readers import IMAGE_EXTS, natural_key, read_image_2d

    if not source.is_dir():
        raise PfsegError(f"{str(source)!r} is not a folder: give a track or smooth output, or a folder of masks")
    folder = source / "masks" if (source / "report.json").is_file() and (source / "masks").is_dir() else source
    files = sorted(
        (f for f in folder.iterdir() if f.is_file() and f.name.lower().endswith(IMAGE_EXTS)),
        key=lambda f: natural_key(f.name),
    )
    if len(files) < 3:
        raise PfsegError(f"{str(folder)!r} holds {len(files)} mask image(s); sysid needs at least 3 frames")
    masks = [read_image_2d(f) > 0 for f in files]
    shapes = {m.shape for m in masks}
    if len(shapes) > 1:
        raise PfsegError(f"the masks in {str(folder)!r} differ in size ({sorted(shapes)}); give one sequence")
    kind = "track output" if folder != source else "mask folder"
    return np.stack(masks), {"path": str(source), "kind": kind, "frames": len(files)}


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
) -> dict:
    """Effective dimension and dynamics of the deformation in ``source``; writes sysid.json and two plots.

    ``source`` is a ``track``/``smooth`` output folder or a folder of mask
    images (one object per frame; the largest component is used).
    """
    from .io.plots import write_k_plot, write_psd_plot
    from .sysid import identify

    source, out = Path(source), Path(out)
    check_output_dir(out, overwrite)
    t0 = time.perf_counter()
    masks, described = _mask_sequence(source)
    try:
        result = identify(
            masks, residual=residual, M=points, signal=signal, max_order=max_order, window=window, segments=segments
        )
    except ValueError as exc:
        raise PfsegError(f"{str(source)!r}: {exc}") from None
    result = {
        "schema_version": REPORT_SCHEMA_VERSION,
        "pfseg_version": __version__,
        "stage": "sysid",
        "command": command,
        "source": described,
        **result,
        "timings": {"total": round(time.perf_counter() - t0, 4)},
    }
    with atomic_output_dir(out, overwrite) as tmp:
        write_json(tmp / "sysid.json", result)
        write_psd_plot(tmp / "psd.png", result)
        write_k_plot(tmp / "k_over_time.png", result)
    return result


def run(
    input_path,
    out,
    config: Config,
    init: str | None = None,
    seed: int = 0,
    overwrite: bool = False,
    progress_factory=None,
    command: str = "",
) -> dict:
    """The whole pipeline into ``out``: track, then smooth and sysid as ``config.pipeline`` says.

    ``tracker.K: auto`` tracks a first pass with ``pipeline.first_pass_K``,
    measures K on it with sysid, and tracks again with that K.  Each stage
    writes its usual outputs to ``out/<stage>/``; ``out/report.json``
    summarises them.  The whole of ``out`` is written atomically.
    """
    from dataclasses import replace

    out = Path(out)
    check_output_dir(out, overwrite)
    pc = config.pipeline
    spec = init or pc.init
    if not spec:
        raise PfsegError("pfseg run needs the first contour: give --init SPEC or pipeline.init in the config")
    auto = config.tracker.K == "auto"
    if pc.smooth and config.tracker.method == "single":
        raise PfsegError(
            "pipeline.smooth: true needs a particle method, but tracker.method is single; "
            "set pipeline.smooth: false or pick deform_pfmt, affine_pfmt or condensation"
        )
    if pc.sysid and pc.sysid_source == "smooth" and not pc.smooth:
        raise PfsegError("pipeline.sysid_source: smooth needs pipeline.smooth: true (or set sysid_source: track)")
    if auto and (config.tracker.method != "deform_pfmt" or not pc.sysid):
        raise PfsegError("tracker.K: auto needs tracker.method: deform_pfmt and pipeline.sysid: true")
    t0 = time.perf_counter()
    stages, timings = {}, {}

    def timed(name, fn, *args, **kwargs):
        t = time.perf_counter()
        result = fn(*args, **kwargs)
        timings[name] = round(time.perf_counter() - t, 4)
        return result

    with atomic_output_dir(out, overwrite) as tmp:
        used = config
        if auto:
            first = replace(config, tracker=replace(config.tracker, K=pc.first_pass_K))
            t1 = timed(
                "first_pass_track",
                track,
                input_path,
                spec,
                tmp / "first_pass" / "track",
                first,
                seed=seed,
                progress_factory=progress_factory,
                command=command,
            )
            s1 = timed(
                "first_pass_sysid",
                sysid,
                tmp / "first_pass" / "track",
                tmp / "first_pass" / "sysid",
                residual=pc.residual,
            )
            K = int(min(max(s1["K"], 3), 256))
            used = replace(config, tracker=replace(config.tracker, K=K))
            stages["first_pass"] = {
                "K_tracked": pc.first_pass_K,
                "K_measured": s1["K"],
                "K_used": K,
                "f_min": s1["f_min"],
                "frames": len(t1["frames"]),
                "outputs": "first_pass/",
            }
        rt = timed(
            "track",
            track,
            input_path,
            spec,
            tmp / "track",
            used,
            seed=seed,
            progress_factory=progress_factory,
            command=command,
        )
        conf = [f.get("confidence") for f in rt["frames"] if f.get("confidence") is not None]
        stages["track"] = {
            "method": rt["method"],
            "K": used.tracker.K if used.tracker.method == "deform_pfmt" else None,
            "frames": len(rt["frames"]),
            "suspect_frames": rt["suspect_frames"],
            "mean_confidence": round(float(np.mean(conf)), 4) if conf else None,
            "warnings": rt["warnings"],
            "outputs": "track/",
        }
        if pc.smooth:
            rs = timed("smooth", smooth, tmp / "track", tmp / "smooth")
            stages["smooth"] = {
                "method": rs["smoother"]["method"],
                "trajectories": rs["smoother"]["trajectories"],
                "mean_dice_tracked_vs_smoothed": rs["mean_dice_tracked_vs_smoothed"],
                "frames_changed": [f["index"] for f in rs["frames"] if f["dice_tracked_vs_smoothed"] < 0.95],
                "outputs": "smooth/",
            }
        if pc.sysid:
            source = tmp / ("smooth" if pc.sysid_source == "smooth" else "track")
            ry = timed("sysid", sysid, source, tmp / "sysid", residual=pc.residual)
            stages["sysid"] = {
                "source": pc.sysid_source,
                "K": ry["K"],
                "f_min": ry["f_min"],
                "M": ry["M"],
                "changes": ry["changes"],
                "ar_coef": ry["spatial_model"]["ar_coef"],
                "outputs": "sysid/",
            }
        timings["total"] = round(time.perf_counter() - t0, 4)
        report = {
            "schema_version": REPORT_SCHEMA_VERSION,
            "pfseg_version": __version__,
            "stage": "run",
            "command": command,
            "input": rt["input"],
            "init": rt["init"],
            "seed": seed,
            "config": config_to_dict(config),
            "stages": stages,
            "timings": timings,
        }
        write_json(tmp / "report.json", report)
    return report
