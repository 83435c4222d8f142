"""The ``pfseg`` command line: one click group, thin commands, errors as one ``error:`` line.

Exit status: 0 success, 2 bad input/config/usage, 1 internal failure,
130 interrupted.
"""

from __future__ import annotations

import os
import sys
import traceback
from pathlib import Path

import click
import yaml

from . import __version__
from .cli_options import (
    Invocation,
    RegistryChoice,
    batch_options,
    command_line,
    config_options,
    labels_option,
    notice,
    pair,
    progress,
    run_options,
)
from .config import SECTIONS, config_to_dict, load_config, updated
from .config_schema import describe_schema, schema_markdown
from .errors import PfsegError
from .signals import Terminated, caused_by, on_sigterm_raise, restore, signalled, stopped


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="pfseg")
def cli():
    """Segment a deforming region through a sequence of images.

    Outline the region once in the first image; pfseg follows it through
    every slice of a volume or frame of a video and writes masks, contours,
    a JSON report and an overview picture.

    \b
    Example:
      pfseg track sample_data/colin27_ventricles.nii.gz \\
            --init sample_data/colin27_ventricles_init.png -o out/demo
    """


@cli.command()
@click.argument("input_path", metavar="INPUT", type=click.Path())
@click.option(
    "--init",
    "init",
    required=True,
    metavar="SPEC",
    help="First contour: a mask image of the first frame (non-zero = inside), a label volume on the "
    "input's grid (each labelled slice is a key frame), circle:X,Y,R, box:X0,Y0,X1,Y1 "
    "(pixels, X = column, Y = row) or auto.",
)
@click.option("-o", "--out", "out", required=True, type=click.Path(), help="Output folder (must be new or empty).")
@click.option(
    "--method",
    type=RegistryChoice(".tracking", "TRACKERS"),
    default=None,
    help="Tracking method (overrides tracker.method).",
)
@click.option(
    "--axis",
    type=RegistryChoice(".io.axes", "AXES"),
    default=None,
    help="Volume axis to slice along (default z, the first axis of SimpleITK's (z, y, x) array).",
)
@click.option("--series", default=None, metavar="UID", help="DICOM SeriesInstanceUID when a folder holds several.")
@click.option(
    "--window",
    default=None,
    metavar="LO,HI",
    help="Fixed intensity window mapped to [0, 1] (e.g. CT: --window -100,200); default robust percentiles.",
)
@click.option("--point", default=None, metavar="X,Y", help="With --init auto: keep the region under this pixel.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of every random draw.")
@click.option("--overwrite", is_flag=True, help="Replace a non-empty output folder.")
@labels_option
@config_options
@run_options
def track(
    input_path, init, out, method, axis, series, window, point, seed, overwrite, labels, config_path, overrides, quiet
):
    """Track the region through INPUT and write masks, contours, report and overview to OUT.

    INPUT is a folder of images (PNG, TIFF, JPEG, BMP; natural order), a
    multi-page TIFF, a volume (.nii, .nii.gz, .mha, .mhd, .nrrd), a DICOM
    series folder, or a video (.mp4, .avi, .mov; needs pfseg[video]).

    \b
    Examples:
      pfseg track slices/ --init circle:120,96,15 -o out/run1
      pfseg track t1.nii.gz --axis z --init labels.nii.gz -o out/t1 --set levelset.iterations=60
      pfseg track cine.mp4 --init auto --point 80,64 -o out/cine -c configs/video.yaml
    """
    from .pipeline import track as run_track

    config = load_config(config_path, overrides)
    from .io.writers import check_output_dir

    check_output_dir(Path(out), overwrite, (config_path,))  # the library is not told of the config file
    # the options win over -c and --set, and are checked as config values are
    config = updated(config, "tracker", method=method)
    config = updated(config, "input", axis=axis, series=series, window=None if window is None else pair(window))
    report = run_track(
        input_path,
        init,
        out,
        config,
        seed=seed,
        point=point,
        overwrite=overwrite,
        progress_factory=lambda n: progress(n, quiet),
        command=command_line(),
        notice=None if quiet else notice,
        labels=labels,
    )
    from . import cli_messages as messages

    messages.tracked(report, out, quiet)


@cli.command()
@click.argument("track_out", metavar="TRACK_OUT", type=click.Path())
@click.option("-o", "--out", "out", required=True, type=click.Path(), help="Output folder (must be new or empty).")
@click.option(
    "--trajectories",
    "-R",
    type=click.IntRange(1, 100000),
    default=None,
    help="Smoothed trajectories per run (overrides smoother.trajectories, default 100).",
)
@click.option(
    "--method",
    type=RegistryChoice(".smc", "BACKWARD"),
    default=None,
    help="Backward sampler (overrides smoother.method, default ffbsi).",
)
@click.option(
    "--moves",
    type=click.IntRange(0, 100),
    default=None,
    help="Sweeps of Metropolis-Hastings moves after backward simulation (overrides smoother.moves, default 0: "
    "backward simulation alone; 2 with -R 32 corrects outlier frames, see docs/usage.md).",
)
@click.option(
    "--halfway-pull",
    type=click.FloatRange(0, 1e6),
    default=None,
    help="Mode-track the moves' halfway proposals, pulled this many times as hard as the filter pulls "
    "(overrides smoother.halfway_pull, default 0: not mode-tracked; 60 keeps shrinking structures, see "
    "docs/benchmarks.md).",
)
@click.option("--seed", type=click.IntRange(0), default=None, help="Seed of the smoother's draws (default 0).")
@click.option("--overwrite", is_flag=True, help="Replace a non-empty output folder.")
@run_options
def smooth(track_out, out, trajectories, method, moves, halfway_pull, seed, overwrite, quiet):
    """Smooth a track offline: later frames correct earlier ones (outlier frames, hesitations between modes).

    TRACK_OUT is a folder `pfseg track` wrote with a particle method; its
    input frames must still be where they were tracked from.  OUT gets the
    same layout as a track (masks/, mask volume, contours.json, overview.png,
    report.json) plus probability/NNNN.png, and the report says per frame
    how much smoothing changed the mask (dice_tracked_vs_smoothed).

    \b
    Example:
      pfseg track t1.nii.gz --init labels.nii.gz -o out/track
      pfseg smooth out/track -o out/smooth --trajectories 200
    """
    from .pipeline import smooth as run_smooth

    report = run_smooth(
        track_out,
        out,
        trajectories=trajectories,
        seed=seed,
        method=method,
        moves=moves,
        halfway_pull=halfway_pull,
        overwrite=overwrite,
        command=command_line(),
    )
    from . import cli_messages as messages

    messages.smoothed(report, out, quiet)


@cli.command()
@click.argument("source", metavar="SOURCE", type=click.Path())
@click.option("-o", "--out", "out", required=True, type=click.Path(), help="Output folder (must be new or empty).")
@click.option(
    "--residual",
    type=click.FloatRange(0, 1, min_open=True, max_open=True),
    default=0.05,
    show_default=True,
    help="Share of the deformation's power allowed above f_min.",
)
@click.option(
    "--points",
    "-M",
    type=click.IntRange(8, 100000),
    default=None,
    help="Points per contour (default: the median perimeter in pixels, at least 64).",
)
@click.option(
    "--signal",
    type=RegistryChoice(".sysid.contours", "SIGNALS"),
    default="normal",
    show_default=True,
    help="Deformation as its normal component (tangential slippage is not deformation) or as x + iy.",
)
@click.option(
    "--max-order",
    type=click.IntRange(1, 20),
    default=3,
    show_default=True,
    help="Largest AR order tried per harmonic (chosen by AIC).",
)
@click.option(
    "--window",
    type=click.IntRange(3, 100000),
    default=None,
    help="Deformations per sliding window for K over time and change detection (default max(8, T/4)).",
)
@click.option(
    "--welch",
    type=click.IntRange(1, 64),
    default=1,
    show_default=True,
    help="Welch segments of each contour (1: one periodogram per frame, averaged over frames).",
)
@click.option(
    "--model",
    type=RegistryChoice(".sysid.shapes", "MODELS"),
    default="both",
    show_default=True,
    help="Landmark shape models of the contours: nonstationary shape activity (nssa), Active Shape Model (asm).",
)
@click.option("--overwrite", is_flag=True, help="Replace a non-empty output folder.")
@run_options
def sysid(source, out, residual, points, signal, max_order, window, welch, model, overwrite, quiet):
    """Estimate how many dimensions the deformation uses (K) and how it evolves.

    SOURCE is a folder `pfseg track` or `pfseg smooth` wrote, or a folder of
    mask images (one object per frame; the largest component is used).
    Writes OUT/sysid.json (M, f_min, K, the spectrum, an AR model per
    harmonic, translation, K over sliding windows, change frames, each
    shape model's one-step modelling error and NSSA's jumps),
    OUT/psd.png, OUT/k_over_time.png and OUT/shape_models.png.

    \b
    Examples:
      pfseg sysid out/track -o out/sysid
      pfseg sysid masks/ -o out/sysid --residual 0.01 --points 256 --window 20
    """
    from .pipeline import sysid as run_sysid

    result = run_sysid(
        source,
        out,
        residual=residual,
        points=points,
        signal=signal,
        max_order=max_order,
        window=window,
        segments=welch,
        overwrite=overwrite,
        command=command_line(),
        model=model,
    )
    from . import cli_messages as messages

    messages.identified(result, out, quiet)


@cli.command("run")
@click.argument("input_path", metavar="INPUT", type=click.Path())
@click.option("-o", "--out", "out", required=True, type=click.Path(), help="Output folder (must be new or empty).")
@click.option(
    "--init", "init", default=None, metavar="SPEC", help="First contour, as for track (overrides pipeline.init)."
)
@click.option(
    "--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of the tracker's random draws."
)
@click.option("--overwrite", is_flag=True, help="Replace a non-empty output folder.")
@labels_option
@config_options
@run_options
def run_pipeline(input_path, out, init, seed, overwrite, labels, config_path, overrides, quiet):
    """Track, smooth and identify in one go, as the config's pipeline section says.

    Writes OUT/track/, OUT/smooth/, OUT/sysid/ (the outputs of each command)
    and OUT/report.json summarising them.  With tracker.K: auto the first
    pass (OUT/first_pass/) measures K and the track uses it.

    \b
    Example:
      pfseg run t1.nii.gz -c configs/pipeline.yaml --init labels.nii.gz -o out/study1
    """
    from .pipeline import run as run_all

    config = load_config(config_path, list(overrides))
    from .io.writers import check_output_dir

    check_output_dir(Path(out), overwrite, (config_path,))  # the library is not told of the config file
    report = run_all(
        input_path,
        out,
        config,
        init=init,
        seed=seed,
        overwrite=overwrite,
        progress_factory=lambda n: progress(n, quiet),
        command=command_line(),
        notice=None if quiet else notice,
        labels=labels,
    )
    from . import cli_messages as messages

    messages.ran(report, out, quiet)


@cli.command()
@click.argument("manifest", metavar="MANIFEST", type=click.Path())
@batch_options
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of every case's random draws.")
@config_options
@run_options
def batch(manifest, out, jobs, only, force, executor, scheduler, case_timeout, seed, config_path, overrides, quiet):
    """Track every case of MANIFEST (CSV or YAML) into OUT, going on past failing cases.

    Each case (input, init, optional id and per-case `set` overrides) is
    tracked into OUT/<id>/ as `pfseg track` would; OUT/batch.csv,
    OUT/batch.json and OUT/index.html say per case: ok / skipped / failed
    with the reason, frames, mean confidence, suspect frames and time.
    Running it again skips the cases already complete for the same config
    and retries the rest.  Exit status 1 when a case failed, 0 otherwise.

    \b
    Examples:
      pfseg batch studies.csv -o out/batch --jobs 2 -c configs/mri.yaml
      pfseg batch studies.csv -o out/batch --only $SLURM_ARRAY_TASK_ID
      pfseg batch studies.csv -o out/batch --executor dask --scheduler tcp://head:8786 --case-timeout 3600
    """
    from .batch import run_batch

    def report_case(row):
        failed = row["status"] == "failed"
        if failed or not quiet:  # a failed case is named even with --quiet
            reason = f" ({row['reason']})" if row["reason"] else ""
            click.echo(f"[{row['index']}] {row['id']}: {row['status']}{reason}", err=failed)

    result = run_batch(
        manifest,
        out,
        jobs=jobs,
        config_path=config_path,
        overrides=overrides,
        seed=seed,
        force=force,
        only=only,
        progress=report_case,
        executor=executor,
        scheduler=scheduler,
        case_timeout=case_timeout,
    )
    ran = [r for r in result["rows"] if r["index"] in set(result["ran"])]
    counts = {s: sum(r["status"] == s for r in ran) for s in ("ok", "skipped", "failed")}
    if not quiet:
        click.echo(
            f"{len(ran)} case(s): {counts['ok']} tracked, {counts['skipped']} already complete, "
            f"{counts['failed']} failed; summary in {out}/batch.csv"
        )
    if result["failed"]:
        raise click.exceptions.Exit(1)


@cli.command("compile")
def compile_command():
    """Compile every method's kernels and the smoother's once after installing (numba caches them on disk),
    so that no later run waits: a first track otherwise spends 10-25 s compiling (on every free CPU, at most 4)."""
    from .stages import compile_kernels

    seconds = compile_kernels(load_config())
    for name, s in seconds.items():
        click.echo(f"{name:20s} {s:6.1f} s")
    where = os.environ.get("NUMBA_CACHE_DIR") or "numba's __pycache__ folders beside pfseg's sources"
    click.echo(f"compiled in {sum(seconds.values()):.1f} s; cached for every later run in {where}")


@cli.group()
def config():
    """Show the resolved configuration and the schema."""


@config.command("show")
@config_options
@click.option("--schema", is_flag=True, help="List every key with its default and allowed values instead.")
@click.option("--markdown", is_flag=True, help="With --schema: as the Markdown reference of docs/configuration.md.")
def config_show(config_path, overrides, schema, markdown):
    """Print the resolved config (defaults <- -c FILE <- --set) as YAML.

    \b
    Example:
      pfseg config show -c configs/mri.yaml --set levelset.iterations=60
    """
    if markdown and not schema:
        raise click.UsageError("--markdown needs --schema")
    config = load_config(config_path, overrides)  # checked with --schema too: a bad -c or --set is not ignored
    if schema:
        click.echo(schema_markdown() if markdown else describe_schema())
        return
    click.echo(yaml.safe_dump(config_to_dict(config), sort_keys=False).rstrip())


# click >= 8.2 raises this for a group called without a command (8.1 prints the help and exits 0); () matches nothing
NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def one_line(exc) -> str:
    return " ".join(str(exc).split())


def main(argv=None):
    """Console entry point: map every failure to an exit status and one line on stderr."""
    argv = sys.argv[1:] if argv is None else list(argv)
    invocation = Invocation(argv)
    previous = on_sigterm_raise()
    try:
        # without standalone mode click returns a command's exit status (batch: 1 when a case failed)
        status = cli.main(args=argv, prog_name="pfseg", standalone_mode=False, obj=invocation)
        if isinstance(status, int) and status:
            sys.exit(status)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.Abort:
        stopped(interrupted=True)
    except NO_ARGS_IS_HELP as exc:  # `pfseg` or `pfseg config` alone: the help, not one line
        click.echo(exc.ctx.get_help() if exc.ctx else exc.format_message(), err=True)
        sys.exit(2)
    except click.UsageError as exc:
        hint = (
            f" (see pfseg {exc.ctx.command_path.split(' ', 1)[1]} --help)"
            if exc.ctx and " " in exc.ctx.command_path
            else " (see pfseg --help)"
        )
        click.echo(f"error: {one_line(exc.format_message())}{hint}", err=True)
        sys.exit(2)
    except PfsegError as exc:
        if invocation.debug:
            traceback.print_exc()
        click.echo(f"error: {one_line(exc)}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        stopped(interrupted=True)
    except Terminated:
        stopped(interrupted=False)
    except Exception as exc:  # an internal failure: say so, keep the traceback for --debug
        if signalled(exc):  # a signal during a lazy import, wrapped
            stopped(interrupted=caused_by(exc, KeyboardInterrupt))
        if invocation.debug:
            traceback.print_exc()
        click.echo(
            f"internal error: {type(exc).__name__}: {one_line(exc)} (rerun with --debug for a traceback)", err=True
        )
        sys.exit(1)
    finally:
        restore(previous)
    sys.exit(0)


__all__ = ["SECTIONS", "cli", "main"]
