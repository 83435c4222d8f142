"""The robust benchmark's cases and the cache of its baselines' per-frame Dice.

Everything that decides a baseline's result on a case lives here or in the
modules :func:`code_hash` covers, so that a change to the report
(``robust.py``) keeps the cache, which takes about three hours to fill.
"""

from __future__ import annotations

import hashlib
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .anatomy import real_case, real_case_names
from .baselines import BASELINES, dice, run_baseline
from .kinds import make_sequence

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache" / "robust"


def code_hash() -> str:
    """Of the code that decides a baseline's result: a change to any of it invalidates the cache."""
    h = hashlib.sha256()
    for name in ("generators.py", "kinds.py", "baselines.py", "anatomy.py", "cases.py"):
        h.update((HERE / name).read_bytes())
    return h.hexdigest()[:12]


def load_case(case: str):
    """(frames, truth, keys) of a case name: ``<kind><seed>`` (e.g. ``a1003``) or a real case's name."""
    from pfseg.io.readers import normalise

    if case in real_case_names():
        c = real_case(case)
        return c.frames, c.truth, c.keys
    seq = make_sequence(case[0], int(case[1:]))
    frames, _ = normalise(seq.frames.copy())  # as pfseg reads a file: robust percentiles to [0, 1]
    return frames, seq.truth, {0: seq.truth[0]}


def per_frame(masks, truth):
    return np.array([dice(m, t) for m, t in zip(masks, truth)])


def _baseline_job(args):
    case, name = args
    frames, truth, keys = load_case(case)
    t0 = time.perf_counter()
    d = per_frame(run_baseline(BASELINES[name], frames, keys), truth)
    return case, name, d, (time.perf_counter() - t0) / max(len(frames) - len(keys), 1)


def cached_baselines(cases, names, jobs):
    """Per-frame Dice of every (case, baseline), from the cache or computed in ``jobs`` processes."""
    folder = CACHE / code_hash()
    folder.mkdir(parents=True, exist_ok=True)
    out, todo = {}, []
    for case in cases:
        for name in names:
            path = folder / f"{case}.{name}.npz"
            if path.exists():
                z = np.load(path)
                out[(case, name)] = (z["dice"], float(z["seconds"]))
            else:
                todo.append((case, name))
    if todo:
        print(f"baselines: {len(todo)} runs not cached, {jobs} process(es)", flush=True)
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for case, name, d, s in pool.map(_baseline_job, todo):
                np.savez(folder / f"{case}.{name}.npz", dice=d, seconds=s)
                out[(case, name)] = (d, s)
    return out
