"""Write ``pfseg/kernel_plan.json``: the kernels each warm-up compiles, for :mod:`pfseg.parallel_compile`.

    python -m pfseg.compile_plan [--check]

Each warm-up of :func:`pfseg.stages.warm_ups` runs in a fresh process on
an empty numba cache while numba's compile events are recorded; the
kernels compiled from Python (the roots, not those compiled inside another
kernel's compile) are kept with their argument types, and those the
warm-up then calls from Python once they are loaded from that cache
(:func:`unplanned_roots`: a kernel compiled inside another first shows no
event of its own).  Then each root is
compiled alone, again in a fresh process on an empty cache, and the
kernels its compile compiles are kept with the seconds of each: what it
costs a process that compiled nothing else.  Run it after changing a kernel's arguments or adding a
kernel (``tests/test_parallel_compile.py`` fails when the plan misses a
kernel the default warm-up compiles); it takes a few minutes.  ``--check``
compares without writing.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import subprocess
import sys
import tempfile
from pathlib import Path

from .config import Config, load_config
from .parallel_compile import PLAN_FILE, SMOOTHER, Root, compile_roots, warm_up_key
from .stages import run_warm_up, warm_ups

# compile seconds are kept to this many decimals: they only order the roots
_DECIMALS = 2


def _compiles(run) -> list[tuple[str, str, float, int]]:
    """numba's compiles during ``run()``: (kernel, types, seconds of its own, depth) for pfseg's kernels.

    A kernel's own seconds leave out the pfseg kernels compiled inside its
    compile and keep numba's own helpers (array constructors, sorts).
    """
    from numba.core import event

    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    try:
        run()
    finally:
        event.unregister("numba:compile", recorder)
    out, stack = [], []  # stack: [start, seconds of the pfseg compiles inside, is pfseg's]
    for ts, ev in recorder.buffer:
        func = ev.data["dispatcher"].py_func
        ours = func.__module__.startswith("pfseg.")
        if ev.is_start:
            stack.append([ts, 0.0, ours])
            continue
        start, inner, _ = stack.pop()
        if not ours:
            continue
        out.append((f"{func.__module__}:{func.__qualname__}", repr(tuple(ev.data["args"])), ts - start - inner,
                    len(stack)))  # fmt: skip
        parent = next((s for s in reversed(stack) if s[2]), None)
        if parent is not None:
            parent[1] += ts - start
    return out


def recorded_roots(key: str, config: Config) -> list[dict]:
    """The kernels warm-up ``key`` compiles from Python in this process, in order: kernel and argument types."""
    if key == SMOOTHER:  # the smoother smooths a warm-up track: its kernels are not the smoother's to list
        run_warm_up(warm_up_key("deform_pfmt", config.levelset.scheme), config)
    compiles = _compiles(lambda: run_warm_up(key, config))
    return [{"kernel": k, "types": t} for k, t, _, depth in compiles if depth == 0]


def root_calls(kernel: str, types: str) -> list[list]:
    """The kernels one root's compile compiles on an empty cache, itself included: [kernel types, own seconds]."""
    compiles = _compiles(lambda: compile_roots([Root(kernel, types, 0.0)]))
    return [[f"{k} {t}", round(s, _DECIMALS)] for k, t, s, _ in compiles]


def unplanned_roots(key: str, roots, config: Config) -> list[dict]:
    """Kernels warm-up ``key`` calls from Python with types ``roots`` lack (:class:`Root` s): kernel and types.

    The roots are compiled (or loaded from the cache) first; a kernel the
    warm-up then gains a signature of is one Python calls.  A kernel first
    compiled inside another's compile is not among the recorded roots even
    when Python calls it later: on a filled cache it loads apart.
    """
    done = compile_roots(roots)
    if done != len(roots):
        raise RuntimeError(f"{len(roots) - done} of the planned roots of {key} are gone or take other types")
    before = kernel_signatures()
    run_warm_up(key, config)
    return [{"kernel": k, "types": t} for k, t in sorted(kernel_signatures() - before)]


def kernel_signatures() -> set[tuple[str, str]]:
    """(module:name, argument types) of every signature pfseg's kernels have in this process."""
    from numba.core.registry import CPUDispatcher

    import pfseg

    out = set()
    for info in pkgutil.walk_packages(pfseg.__path__, "pfseg."):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == info.name:
                out |= {(f"{info.name}:{name}", repr(tuple(sig))) for sig in value.signatures}
    return out


def _child(args: list[str], cache: str):
    """Run ``python -m pfseg.compile_plan ARGS`` on numba cache ``cache``; its last line of output, parsed."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    done = subprocess.run([sys.executable, "-m", "pfseg.compile_plan", *args], env=env, check=True,
                          capture_output=True, text=True)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def _roots(key: str) -> list[dict]:
    """Warm-up ``key``'s roots: those its compile events show, then those it calls once they are loaded."""
    with tempfile.TemporaryDirectory() as cache:
        roots = _child(["--record", key], cache)
        while True:
            listed = Path(cache) / "roots.json"
            listed.write_text(json.dumps(roots), encoding="utf-8")
            extra = _child(["--unplanned", key, str(listed)], cache)
            if not extra:
                return roots
            roots += extra


def plan(config: Config) -> dict:
    """Every warm-up's roots with what their compiles compile, each recorded in a fresh process on an empty cache."""
    out: dict[str, list] = {}
    calls: dict[tuple, list] = {}
    track = warm_up_key("deform_pfmt", config.levelset.scheme)
    for key in warm_ups(config):
        roots = _roots(key)
        if key == SMOOTHER:  # its warm-up tracks first: the tracker's roots are the tracker's warm-up's
            tracked = {(r["kernel"], r["types"]) for r in out[track]}
            roots = [r for r in roots if (r["kernel"], r["types"]) not in tracked]
        for root in roots:
            ident = (root["kernel"], root["types"])
            if ident not in calls:
                with tempfile.TemporaryDirectory() as cache:
                    calls[ident] = _child(["--calls", root["kernel"], root["types"]], cache)
            root["calls"] = calls[ident]
            root["seconds"] = round(sum(s for _, s in calls[ident]), _DECIMALS)
        out[key] = roots
    return {"warm_ups": out}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="compare with the plan file, do not write it")
    # in the child processes: one warm-up's roots, one root's compiles
    parser.add_argument("--record", metavar="KEY", help=argparse.SUPPRESS)
    parser.add_argument("--calls", nargs=2, metavar=("KERNEL", "TYPES"), help=argparse.SUPPRESS)
    parser.add_argument("--unplanned", nargs=2, metavar=("KEY", "ROOTS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.record:
        print(json.dumps(recorded_roots(args.record, load_config())))
        return 0
    if args.calls:
        print(json.dumps(root_calls(*args.calls)))
        return 0
    if args.unplanned:
        key, listed = args.unplanned
        roots = [Root(r["kernel"], r["types"], 0.0) for r in json.loads(Path(listed).read_text(encoding="utf-8"))]
        print(json.dumps(unplanned_roots(key, roots, load_config())))
        return 0
    text = json.dumps(plan(load_config()), indent=1) + "\n"
    if args.check:
        same = PLAN_FILE.exists() and _kernels(json.loads(PLAN_FILE.read_text(encoding="utf-8"))) == _kernels(
            json.loads(text)
        )
        print("the plan is current" if same else "the plan differs: run python -m pfseg.compile_plan")
        return 0 if same else 1
    PLAN_FILE.write_text(text, encoding="utf-8")
    print(f"wrote {PLAN_FILE}")
    return 0


def _kernels(data: dict) -> dict:
    """Each warm-up's (kernel, types) pairs, without the seconds (which differ between runs)."""
    return {k: sorted((r["kernel"], r["types"]) for r in roots) for k, roots in data["warm_ups"].items()}


if __name__ == "__main__":
    sys.exit(main())
