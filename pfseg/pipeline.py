"""Library entry points behind the CLI commands: read -> config -> init -> track -> write."""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .config import Config, config_to_dict
from .init import initial_masks
from .io.overview import write_overview
from .io.readers import AXES, read_sequence
from .io.writers import (REPORT_SCHEMA_VERSION, atomic_output_dir, check_output_dir, contours_document,
                         write_json, write_mask_volume, write_masks)
from .tracking import TRACKERS, assess, run_schedule, warm_up


def frame_report(result, geometry) -> dict:
    entry = {"index": result.index, "key": result.is_key, "source": result.source, "area_px": result.area,
             "energy": round(result.energy, 6), "seconds": round(result.seconds, 5)}
    if geometry.is_volume:
        other = [a for a in range(3) if a != AXES[geometry.axis]]
        # (z, y, x) array axes map to ITK spacing (x, y, z) reversed
        sp = geometry.spacing[::-1]
        entry["area_mm2"] = round(result.area * sp[other[0]] * sp[other[1]], 4)
    entry.update({k: round(v, 6) if isinstance(v, float) else v for k, v in result.extra.items()})
    return entry


def track(input_path, init: str, out, config: Config, seed: int = 0, point: str | None = None,
          overwrite: bool = False, progress_factory=None, command: str = "") -> dict:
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
    timings = {}
    t0 = time.perf_counter()
    inp = config.input
    sequence = read_sequence(input_path, axis=inp.axis, series=inp.series, window=inp.window,
                             percentiles=inp.percentiles)
    timings["read"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    keys = initial_masks(init, sequence, point=point, auto_iterations=config.init.auto_iterations,
                         min_area=config.init.min_area)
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
    if not masks.any(axis=(1, 2)).all():
        lost = [int(t) for t in np.flatnonzero(~masks.any(axis=(1, 2)))]
        lost_note = f"region lost (empty mask) in frames {lost}"
    else:
        lost_note = None

    t3 = time.perf_counter()
    report = {
        "schema_version": REPORT_SCHEMA_VERSION,
        "pfseg_version": __version__,
        "command": command,
        "python": platform.python_version(),
        "platform": sys.platform,
        "input": sequence.describe(),
        "init": {"spec": init, "point": point, "key_frames": sorted(int(k) for k in keys)},
        "config": config_to_dict(config),
        "seed": seed,
        "method": tracker.name,
        "warnings": [lost_note] if lost_note else [],
        "frames": [frame_report(r, sequence.geometry) for r in result.frames],
    }
    with atomic_output_dir(out, overwrite) as tmp:
        write_masks(tmp, masks)
        if config.output.probability:
            write_masks(tmp, [r.probability for r in result.frames], folder_name="probability", binary=False)
        history = getattr(tracker, "history", None)
        if history is not None:
            history.save(tmp / "particles.npz")
        volume_name = write_mask_volume(tmp, masks, sequence.geometry)
        write_json(tmp / "contours.json", contours_document(masks, sequence.geometry, config.output.contour_points))
        write_overview(tmp / "overview.png", sequence.frames, masks, keys=set(keys),
                       n_show=config.output.overview_frames,
                       title=f"pfseg {tracker.name}: {Path(str(input_path)).name}")
        timings["write"] = time.perf_counter() - t3
        timings["total"] = time.perf_counter() - t0
        report["outputs"] = {"masks": "masks/", "mask_volume": volume_name, "contours": "contours.json",
                             "overview": "overview.png",
                             "probability": "probability/" if config.output.probability else None,
                             "particles": "particles.npz" if history is not None else None}
        report["suspect_frames"] = [r.index for r in result.frames if r.extra.get("suspect")]
        report["timings"] = {k: round(v, 4) if isinstance(v, float) else v for k, v in timings.items()}
        write_json(tmp / "report.json", report)
    return report
