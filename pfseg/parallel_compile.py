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
helper that fails is ignored.  A marker file in numba's cache folder, named
by the kernels' sources (:func:`pfseg.compile_cache.cache_key`) and the
warm-up, records a warm-up that ran on that cache, so later runs start no
helper (their kernels load in a fraction of a second).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .compile_cache import cache_key

PLAN_FILE = Path(__file__).resolve().parent / "kernel_plan.json"
# at most this many processes compile at once: the plan's default warm-up has two roots of 5.6 and 3.2 s among
# 14, so a third process would wait on the longest
MAX_PROCESSES = 4
# a helper still compiling after this long is left to finish on its own: the warm-up compiles what it lacks
HELPER_TIMEOUT_S = 300.0
SMOOTHER = "smoother"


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

    A root costs a list the seconds of the kernels it calls that the list
    does not compile already (:attr:`Root.calls`), so roots sharing callees
    go together.  Deterministic (ties go to the lower-numbered list), so a
    helper given its number computes the same split as the process that
    started it.
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    out: list[list[Root]] = [[] for _ in range(n)]
    load = [0.0] * n
    have: list[set] = [set() for _ in range(n)]

    def after(root, j):
        return load[j] + sum(s for k, s in root.calls if k not in have[j])

    for root in sorted(roots, key=lambda r: -r.seconds):
        i = min(range(n), key=lambda j: (after(root, j), j))
        load[i] = after(root, i)
        out[i].append(root)
        have[i].update(k for k, _ in root.calls)
    return out


def compile_roots(roots) -> int:
    """Compile (or load from numba's cache) each root for its argument types; how many compiled without error.

    A root the code no longer has, or whose types do not parse or type-check,
    is skipped: the warm-up compiles what it needs.
    """
    from numba.core import types

    done = 0
    for root in roots:
        module, _, name = root.kernel.partition(":")
        try:
            dispatcher = getattr(importlib.import_module(module), name)
            # the plan's own file, written from numba's repr of the types: evaluated among numba's type names only
            signature = eval(root.types, {"__builtins__": {}}, vars(types))  # noqa: S307
            dispatcher.compile(signature)
        except Exception:  # noqa: BLE001 - any failure only leaves this kernel to the warm-up
            continue
        done += 1
    return done


def usable_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def marker(key: str) -> Path | None:
    """The file recording that warm-up ``key`` ran on numba's current cache; None without a cache folder."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        return None
    return Path(folder) / f"pfseg-warm-{_build()}-{key.replace('/', '-')}"


@lru_cache(maxsize=1)
def _build() -> str:
    """This build's :func:`~pfseg.compile_cache.cache_key` (a hash of the kernels' sources), computed once."""
    return cache_key()


def precompile(keys, processes: int | None = None, plan_file: Path = PLAN_FILE) -> int:
    """Compile the roots of warm-ups ``keys`` in up to ``processes`` processes; how many processes ran (0: none).

    Nothing runs when every warm-up's :func:`marker` is there (they ran on
    this cache), when there is no cache folder to share or no plan for them,
    or when only one CPU is free (the warm-up itself is as fast then).
    ``processes`` defaults to the free CPUs, at most :data:`MAX_PROCESSES`;
    ``plan_file`` is the plan to read (the package's).
    """
    keys = list(keys)
    marks = [marker(k) for k in keys]
    if any(m is None for m in marks) or all(m.exists() for m in marks if m is not None):
        return 0
    roots = roots_of(keys, load_plan(Path(plan_file)))
    n = min(usable_cpus(), MAX_PROCESSES) if processes is None else processes
    n = min(n, len(roots))
    if n < 2:
        return 0
    split = shares(roots, n)
    helpers = [h for h in (_start_helper(keys, i, n, plan_file) for i in range(1, n)) if h is not None]
    try:
        compile_roots(split[0])
        for helper in helpers:
            try:
                helper.wait(timeout=HELPER_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                pass
    finally:  # interrupted (or a helper past its time): no helper outlives the run
        for helper in helpers:
            if helper.poll() is None:
                helper.kill()
                helper.wait()
    return n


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
    cmd = [sys.executable, "-m", "pfseg.parallel_compile", "--share", str(i), "--of", str(n), "--plan",
           str(plan_file), *keys]  # fmt: skip
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def main(argv=None) -> int:
    """A helper's entry: compile share ``--share`` of ``--of`` of the named warm-ups' roots."""
    parser = argparse.ArgumentParser(description="compile one share of pfseg warm-ups' kernels into numba's cache")
    parser.add_argument("--share", type=int, required=True)
    parser.add_argument("--of", type=int, required=True)
    parser.add_argument("--plan", type=Path, default=PLAN_FILE)
    parser.add_argument("keys", nargs="+")
    args = parser.parse_args(argv)
    compile_roots(shares(roots_of(args.keys, load_plan(args.plan)), args.of)[args.share])
    return 0


if __name__ == "__main__":
    sys.exit(main())
