"""First-run compile time of pfseg's numba kernels, and the run after it (`make bench-compile`).

    python -m benchmarks.compile_time [--markdown FILE]

Tracks the sample ventricle slab (12 slices) twice with ``pfseg track``,
each in a fresh process whose numba cache is an empty temporary folder
(``NUMBA_CACHE_DIR``) the first time and the one the first run filled the
second time, and reports ``timings.compile`` and ``timings.track`` of each
``report.json``.  The first is what a user waits for after installing.
Then a first run again, pinned to one CPU: its kernels compile in one
process, as on a single-core machine (:mod:`pfseg.parallel_compile` starts
no helper there).
Then ``pfseg compile`` on another empty cache (its whole process timed),
and a track on the cache it filled.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .markdown import emit

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_data"


PINNABLE = hasattr(os, "sched_setaffinity")


def _one_cpu():
    """In the child: run on one CPU only, so the compile is the one a single-core machine gets."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def timed_track(cache: Path, out: Path, one_cpu: bool = False) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    cmd = [sys.executable, "-c", "from pfseg.entry import main; main()", "track",
           str(SAMPLE / "colin27_ventricles.nii.gz"), "--init", str(SAMPLE / "colin27_ventricles_init.png"),
           "-c", str(ROOT / "configs" / "mri.yaml"), "-o", str(out), "-q"]  # fmt: skip
    subprocess.run(cmd, env=env, check=True, capture_output=True, preexec_fn=_one_cpu if one_cpu else None)
    return json.loads((out / "report.json").read_text(encoding="utf-8"))["timings"]


def timed_compile(cache: Path) -> float:
    """Wall seconds of ``pfseg compile`` in a fresh process on the numba cache ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from pfseg.entry import main; main()", "compile"], env=env, check=True,
                   capture_output=True)  # fmt: skip
    return time.perf_counter() - t0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "numba"
        first = timed_track(cache, Path(tmp) / "first")
        second = timed_track(cache, Path(tmp) / "second")
        # pinning needs Linux's affinity call: elsewhere the row is left out
        single = timed_track(Path(tmp) / "numba-one-cpu", Path(tmp) / "one", one_cpu=True) if PINNABLE else None
        compiled = Path(tmp) / "compiled"
        compile_seconds = timed_compile(compiled)
        after = timed_track(compiled, Path(tmp) / "after")
    lines = [
        "| run | compile | track (12 slices) |",
        "|---|---|---|",
        f"| first, empty numba cache | {first['compile']:.1f} s | {first['track']:.1f} s |",
        f"| second, cache filled | {second['compile']:.1f} s | {second['track']:.1f} s |",
        *(
            [
                f"| first, empty cache, one CPU (compiled in one process) | {single['compile']:.1f} s | {single['track']:.1f} s |"
            ]
            if single
            else []
        ),
        f"| `pfseg compile` (every method and the smoother), empty cache | {compile_seconds:.1f} s (whole process) | |",
        f"| first track after `pfseg compile` | {after['compile']:.1f} s | {after['track']:.1f} s |",
    ]
    emit("\n".join(lines), args.markdown)


if __name__ == "__main__":
    main()
