"""The options every pfseg command shares, and what main() hands the commands (click's context object).

Like rasterio's ``rio`` options module: one decorator per group of options,
so every command spells them the same way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import shlex
import sys

import click


@dataclasses.dataclass
class Invocation:
    """What main() was called with and what the parsed options asked of it (click's context object)."""

    argv: list
    debug: bool = False


def command_line() -> str:
    """The command as the user typed it, for the reports (main's argv, not the process's)."""
    ctx = click.get_current_context()
    if isinstance(ctx.obj, Invocation):
        return shlex.join(["pfseg", *ctx.obj.argv])
    return ctx.command_path


def config_options(fn):
    """-c FILE and repeatable --set section.key=value, shared by every command that takes a config."""
    fn = click.option(
        "--set",
        "overrides",
        multiple=True,
        metavar="SECTION.KEY=VALUE",
        help="Override one config key, e.g. --set levelset.iterations=60 (repeatable).",
    )(fn)
    fn = click.option(
        "-c",
        "--config",
        "config_path",
        type=click.Path(dir_okay=False),
        default=None,
        help="YAML config file (see configs/); defaults apply to keys it leaves out.",
    )(fn)
    return fn


def _remember_debug(ctx, param, value):
    # read by main() when a command fails, after click has parsed the option (not searched for in argv)
    if value and isinstance(ctx.obj, Invocation):
        ctx.obj.debug = True


def run_options(fn):
    fn = click.option(
        "--debug", is_flag=True, expose_value=False, callback=_remember_debug, help="Show a traceback on errors."
    )(fn)
    fn = click.option(
        "--quiet", "-q", is_flag=True,
        help="No progress bar and no summary line; warnings, suspect frames and failed cases still go to stderr.",
    )(fn)  # fmt: skip
    return fn


class RegistryChoice(click.Choice):
    """A choice among a registry's names, imported when a command first needs them, not when the CLI loads.

    The registries live beside numba kernels; ``pfseg --help`` and a usage error should not wait for those
    to import. ``module`` (relative to pfseg) holds the registry ``name``: a mapping or a tuple of names.
    """

    def __init__(self, module: str, name: str):
        self._where, self._names = (module, name), None
        super().__init__([])

    @property
    def choices(self):
        if self._names is None:
            module, name = self._where
            self._names = tuple(getattr(importlib.import_module(module, __package__), name))
        return self._names

    @choices.setter
    def choices(self, value):  # click.Choice.__init__ assigns it: the names come from the registry instead
        pass


def labels_option(fn):
    """``--labels FILE``: names and colours of the objects of a labelled --init."""
    return click.option(
        "--labels", "labels", default=None, type=click.Path(), metavar="FILE",
        help="Names (and colours) of the --init's label values: an ITK-SNAP label file, a Slicer colour "
        "table, or VALUE NAME lines (default label_<value>).",
    )(fn)  # fmt: skip


def batch_options(fn):
    """Where and how a batch runs: -o, --jobs, --only, --force, --executor, --scheduler, --case-timeout."""
    from .executors import EXECUTORS, MAX_CASE_TIMEOUT

    options = [
        click.option("-o", "--out", "out", required=True, type=click.Path(),
                     help="Output folder: one folder per case, index.html, batch.json and batch.csv."),
        click.option("--jobs", "-j", type=click.IntRange(1, 256), default=1, show_default=True,
                     help="Cases tracked at once, each in its own process (dask: the LocalCluster's workers)."),
        click.option("--only", type=click.IntRange(0), default=None, metavar="INDEX",
                     help="Track only case INDEX (0-based), e.g. --only $SLURM_ARRAY_TASK_ID."),
        click.option("--force", is_flag=True, help="Redo cases whose outputs are complete for the same config."),
        click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True,
                     help="local: this machine's processes; dask: tasks on a Dask cluster (pfseg[dask])."),
        click.option("--scheduler", metavar="ADDRESS", default=None,
                     help="--executor dask: the scheduler's address, e.g. tcp://10.0.0.5:8786 (default: a "
                          "LocalCluster of --jobs workers)."),
        click.option("--case-timeout", type=click.FloatRange(0, MAX_CASE_TIMEOUT, min_open=True), default=None, metavar="SECONDS",
                     help="Stop a case after SECONDS; it is recorded as failed with the reason timeout."),
    ]  # fmt: skip
    for option in reversed(options):
        fn = option(fn)
    return fn


@contextlib.contextmanager
def progress(total, quiet):
    """A tqdm bar on stderr, drawn only on a terminal and without --quiet."""
    from tqdm import tqdm

    with tqdm(
        total=total, unit="frame", file=sys.stderr, disable=quiet or not sys.stderr.isatty(), dynamic_ncols=True
    ) as bar:
        yield bar


def pair(text: str):
    """``LO,HI`` as numbers where they are numbers (the config check names what is wrong otherwise)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        return [float(p) for p in parts]
    except ValueError:
        return text


def notice(message: str) -> None:
    """A line on stderr that tells what a run is doing (not an error): ``note: ...``."""
    click.echo(f"note: {message}", err=True)
