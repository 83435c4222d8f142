"""Compile a warm-up's numba kernels in several processes at once, from a plan of their argument types.

numba compiles one kernel at a time in a process (its compiler holds a
global lock), so a first run's warm-up compiled its 48 kernels on one core
for about 20 s while the other idled.  ``kernel_plan.json`` (beside this
file, written by ``python -m pfseg.compile_plan``) lists, for every
warm-up, the kernels it calls from Python (the roots: the kernels they call
compile with them), each with the argument types it is called with and the
seconds its compile took.  :func:`precompile` splits those roots among
processes, longest first onto the least loaded (:func:`shares`); each
compiles its share into numba's cache (helpers started as ``python -m
pfseg.parallel_compile``), and the warm-up that follows loads them.

Nothing depends on the plan being right: a kernel it misses, or types it
got wrong, are compiled by the warm-up as before, only not in parallel; a
helper that fails is ignored, one still running at :data:`HELPERS_DEADLINE_S`
is stopped, and one whose parent is gone stops itself.  A marker file in
numba's cache folder, named by the kernels' sources (their bytes, and the
times and sizes numba checks) and the warm-up, records a warm-up that ran on
that cache, so later runs start no helper (their kernels load in a fraction
of a second).

All the signatures of one kernel are compiled by one process: numba names a
kernel's cache files by counting its index's entries, unlocked, so two
processes saving two signatures of one kernel at once could both take one
file name.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import importlib
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .compile_cache import cache_key, kernel_sources
from .cores import usable_cores
from .parent_watch import exit_with_parent

PLAN_FILE = Path(__file__).resolve().parent / "kernel_plan.json"
# at most this many processes compile at once: one root's compile (the deform move's, about 10 s alone) bounds a
# warm-up, which three processes reach already; a fourth only shortens `pfseg compile`'s union of warm-ups
MAX_PROCESSES = 4
# helpers still compiling this long after they started are stopped: the warm-up compiles what they did not save
# (a whole warm-up compiles in about 20 s on one core)
HELPERS_DEADLINE_S = 120.0
SMOOTHER = "smoother"
# the syntax of a plan's argument types: numba's repr of a tuple of types, nothing else evaluated
_TYPE_NODES = (ast.Expression, ast.Tuple, ast.Call, ast.Name, ast.Constant, ast.keyword, ast.Load)


@dataclass(frozen=True)
class Root:
    """One kernel a warm-up calls from Python: ``module:name``, its argument types (numba's repr), compile seconds.

    ``calls`` are the kernels its compile compiles, itself included, each
    ``(module:name types, seconds of its own)``: two roots calling one
    kernel compile it twice in two processes, once in one.  ``seconds`` is
    their sum.
    """

    kernel: str
    types: str
    seconds: float
    calls: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "seconds", float(self.seconds))
        calls = tuple((str(k), float(v)) for k, v in self.calls) or ((f"{self.kernel} {self.types}", self.seconds),)
        object.__setattr__(self, "calls", calls)


def warm_up_key(method: str, scheme: str) -> str:
    """The plan's name of the warm-up of tracker ``method`` with level-set scheme ``scheme``."""
    return f"{method}/{scheme}"


@lru_cache(maxsize=1)
def load_plan(path: Path = PLAN_FILE) -> dict[str, tuple[Root, ...]]:
    """The plan: warm-up name -> its roots; empty if the file is absent or unreadable."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        return {k: tuple(Root(**r) for r in roots) for k, roots in data["warm_ups"].items()}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def roots_of(keys, plan=None) -> list[Root]:
    """The roots of the warm-ups ``keys``, each (kernel, types) once, in the plan's order."""
    plan = load_plan() if plan is None else plan
    seen, out = set(), []
    for key in keys:
        for root in plan.get(key, ()):
            if (root.kernel, root.types) not in seen:
                seen.add((root.kernel, root.types))
                out.append(root)
    return out


def shares(roots, n: int) -> list[list[Root]]:
    """``roots`` split into ``n`` lists of near-equal seconds: longest first, each where it ends soonest.

    A kernel's roots (its signatures) go to one list together (see the
    module's docstring).  They cost a list the seconds of the kernels they
    call that the list does not compile already (:attr:`Root.calls`), so
    roots sharing callees go together.  Deterministic (ties go to the
    lower-numbered list), so a helper given its number computes the same
    split as the process that started it.

    Parameters
    ----------
    roots : sequence of Root
    n : int
        How many lists, at least 1.

    Returns
    -------
    list of n lists of Root
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    groups: dict[str, list[Root]] = {}
    for root in roots:
        groups.setdefault(root.kernel, []).append(root)
    out: list[list[Root]] = [[] for _ in range(n)]
    load = [0.0] * n
    have: list[set] = [set() for _ in range(n)]

    def after(calls, j):
        return load[j] + sum(s for k, s in calls.items() if k not in have[j])

    for group in sorted(groups.values(), key=lambda g: -sum(r.seconds for r in g)):
        calls = {k: s for root in group for k, s in root.calls}
        i = min(range(n), key=lambda j: (after(calls, j), j))
        load[i] = after(calls, i)
        out[i].extend(group)
        have[i].update(calls)
    return out


def compile_roots(roots) -> int:
    """Compile (or load from numba's cache) each root for its argument types; how many compiled without error.

    A root the code no longer has, or whose types do not parse or type-check,
    is skipped: the warm-up compiles what it needs.
    """
    done = 0
    for root in roots:
        module, _, name = root.kernel.partition(":")
        try:
            dispatcher = getattr(importlib.import_module(module), name)
            dispatcher.compile(parsed_types(root.types))
        except Exception:  # noqa: BLE001 - any failure only leaves this kernel to the warm-up
            continue
        done += 1
    return done


def parsed_types(text: str) -> tuple:
    """The numba types of ``text``, numba's repr of a tuple of them (``(Array(float64, 2, 'C', ...), int64)``).

    Only a tuple of calls, names and constants is evaluated, among numba's
    type classes and instances: a plan is package data, but no file read
    should run code.
    """
    from numba.core import types

    tree = ast.parse(text, mode="eval")
    if not isinstance(tree.body, ast.Tuple) or any(not isinstance(n, _TYPE_NODES) for n in ast.walk(tree)):
        raise ValueError(f"not a tuple of numba types: {text!r}")
    names = {
        k: v for k, v in vars(types).items()
        if isinstance(v, types.Type) or (isinstance(v, type) and issubclass(v, types.Type))
    }  # fmt: skip
    return eval(compile(tree, "<plan>", "eval"), {"__builtins__": {}}, names)  # noqa: S307


def marker(key: str) -> Path | None:
    """The file recording that warm-up ``key`` ran on numba's current cache; None without a cache folder.

    Named by the kernels' sources and the times and sizes numba checks them
    by: a source touched (a checkout there and back) makes numba compile it
    again, in parallel again.
    """
    folder = os.environ.get("NUMBA_CACHE_DIR")
    build = _build()
    if not folder or build is None:
        return None
    return Path(folder) / f"pfseg-warm-{build}-{key.replace('/', '-')}"


@lru_cache(maxsize=1)
def _build() -> str | None:
    """A hash of the kernels' sources and their file stamps, computed once; None if a source cannot be read."""
    try:
        stamps = [(p.stat().st_mtime_ns, p.stat().st_size) for p in kernel_sources()]
        return hashlib.sha256(f"{cache_key()} {stamps}".encode()).hexdigest()[:12]
    except (OSError, RuntimeError, ValueError):  # as compile_cache.configure: a source unreadable, not UTF-8
        return None


def precompile(keys, processes: int | None = None, plan_file: Path = PLAN_FILE) -> int:
    """Compile the roots of warm-ups ``keys`` in this process and helpers; how many processes compiled (0: none).

    Nothing runs when every warm-up's :func:`marker` is there (they ran on
    this cache), when there is no cache folder to share, or one this
    process cannot write, when the plan has nothing for them, or when only
    one process may run.

    Parameters
    ----------
    keys : iterable of str
        Warm-up names (:func:`warm_up_key`, :data:`SMOOTHER`).
    processes : int, optional
        At most this many processes, this one included: a batch case's
        share of the cores (``tracker.workers``).  Default: the CPUs this
        process may run on, at most :data:`MAX_PROCESSES`.
    plan_file : Path
        The plan to read (the package's).

    Returns
    -------
    int
        1 + the helpers started, or 0 when nothing ran.
    """
    keys = list(keys)
    marks = [marker(k) for k in keys]
    folder = os.environ.get("NUMBA_CACHE_DIR", "")
    if any(m is None for m in marks) or all(m.exists() for m in marks if m is not None):
        return 0
    if not os.access(folder, os.W_OK):  # nothing a helper compiled could be saved
        return 0
    roots = roots_of(keys, load_plan(Path(plan_file)))
    n = min(usable_cores(), MAX_PROCESSES) if processes is None else processes
    n = min(n, len(roots))
    if n < 2:
        return 0
    split = shares(roots, n)
    helpers = [h for h in (_start_helper(keys, i, n, plan_file) for i in range(1, n)) if h is not None]
    deadline = time.monotonic() + HELPERS_DEADLINE_S
    try:
        compile_roots(split[0])
        for helper in helpers:
            try:
                helper.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    finally:  # interrupted, or helpers past the deadline: none outlives this call
        for helper in helpers:
            if helper.poll() is None:
                helper.kill()
                helper.wait()
    return 1 + len(helpers)


def mark_warm(keys) -> None:
    """Record that the warm-ups ``keys`` ran on numba's current cache (see :func:`marker`)."""
    for key in keys:
        path = marker(key)
        if path is not None:
            try:
                path.touch()
            except OSError:  # a read-only cache: later runs only start helpers again
                pass


def _start_helper(keys, i: int, n: int, plan_file: Path):
    """A process compiling share ``i`` of ``n`` of the warm-ups ``keys``, or None if it cannot start."""
    if not sys.executable:  # an embedded interpreter: no Python to start
        return None
    cmd = [sys.executable, "-m", "pfseg.parallel_compile", "--share", str(i), "--of", str(n), "--plan",
           str(plan_file), "--parent", str(os.getpid()), *keys]  # fmt: skip
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except (OSError, ValueError):
        return None


def main(argv=None) -> int:
    """A helper's entry: compile share ``--share`` of ``--of`` of the named warm-ups' roots."""
    parser = argparse.ArgumentParser(description="compile one share of pfseg warm-ups' kernels into numba's cache")
    parser.add_argument("--share", type=int, required=True)
    parser.add_argument("--of", type=int, required=True)
    parser.add_argument("--plan", type=Path, default=PLAN_FILE)
    parser.add_argument("--parent", type=int, default=None, help="stop when this process is gone")
    parser.add_argument("keys", nargs="+")
    args = parser.parse_args(argv)
    if args.parent is not None:  # a batch case killed at its time limit: its helpers stop too
        exit_with_parent(args.parent)
    compile_roots(shares(roots_of(args.keys, load_plan(args.plan)), args.of)[args.share])
    return 0


if __name__ == "__main__":
    sys.exit(main())
