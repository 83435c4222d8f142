"""The parallel compile: its split, its helpers, and the plan kept current (pfseg/parallel_compile.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pfseg import parallel_compile as pc
from pfseg.config import load_config

RHO = "pfseg.levelset.kernels.measures:rho"


def _roots(seconds):
    return [pc.Root(f"m:k{i}", "()", s) for i, s in enumerate(seconds)]


@given(st.lists(st.floats(0.0, 10.0), max_size=30), st.integers(1, 5))
def test_shares_split_every_root_once_and_near_evenly(seconds, n):
    roots = _roots(seconds)
    split = pc.shares(roots, n)
    assert len(split) == n
    assert sorted(r.kernel for part in split for r in part) == sorted(r.kernel for r in roots)
    loads = [sum(r.seconds for r in part) for part in split]
    # longest first onto the least loaded: no list exceeds the mean by more than one root
    assert max(loads) <= sum(seconds) / n + max(seconds, default=0.0) + 1e-9
    assert pc.shares(roots, n) == split  # a helper given its number computes the same split


def test_shares_put_roots_sharing_a_callee_together():
    d = pc.Root("m:d", "()", 4.0)
    a = pc.Root("m:a", "()", 4.0, (("m:x ()", 3.0), ("m:a ()", 1.0)))
    b = pc.Root("m:b", "()", 4.0, (("m:x ()", 3.0), ("m:b ()", 1.0)))
    # by their seconds alone b would join d (8 s against 4); with a it adds 1 s, as x is compiled there already
    assert pc.shares([d, a, b], 2) == [[d], [a, b]]
    assert pc.shares(_roots([5.6, 3.2, 2.5]), 2) == [[_roots([5.6])[0]], _roots([5.6, 3.2, 2.5])[1:]]
    with pytest.raises(ValueError, match="at least 1"):
        pc.shares([], 0)


def test_a_kernels_signatures_go_to_one_list():
    """numba names a kernel's cache files unlocked: two processes saving two of its signatures could clash."""
    a32, a64 = pc.Root("m:a", "(float32,)", 3.0), pc.Root("m:a", "(float64,)", 3.0)
    split = pc.shares([a32, a64, pc.Root("m:b", "()", 3.0)], 2)
    assert [a32, a64] in split


def test_roots_of_lists_each_kernel_and_types_once():
    a, b, c = pc.Root("m:a", "()", 1.0), pc.Root("m:b", "()", 2.0), pc.Root("m:a", "(int64,)", 1.0)
    plan = {"x": (a, b), "y": (b, c)}
    assert pc.roots_of(["x", "y"], plan) == [a, b, c]
    assert pc.roots_of(["absent"], plan) == []


def test_compile_roots_skips_what_the_code_no_longer_has():
    good = pc.Root(RHO, "(float64, int64, float64)", 0.1)
    gone = [pc.Root("pfseg.levelset.kernels.measures:no_such_kernel", "(float64,)", 0.1),
            pc.Root(RHO, "(float64,)", 0.1),  # types it no longer takes
            pc.Root(RHO, "(__import__('os'),)", 0.1)]  # fmt: skip
    assert pc.compile_roots([good, *gone]) == 1


@pytest.mark.parametrize("text", ["(np.float64,)", "(ctypes.CDLL(None),)", "float64", "(float64, [1])", "(open,)"])
def test_only_numba_types_are_evaluated(text):
    with pytest.raises((ValueError, NameError)):
        pc.parsed_types(text)


def test_parsed_types_reads_numbas_repr():
    from numba.core import types

    got = pc.parsed_types("(Array(float64, 2, 'C', False, aligned=True), int64, UniTuple(int64, 2))")
    assert got == (types.Array(types.float64, 2, "C"), types.int64, types.UniTuple(types.int64, 2))


def test_an_unreadable_plan_is_empty(tmp_path):
    (tmp_path / "plan.json").write_text("{not json")
    assert pc.load_plan(tmp_path / "plan.json") == {}
    assert pc.load_plan(tmp_path / "absent.json") == {}


def _tiny_plan(tmp_path):
    """Two cheap kernels of two names: one for this process, one for a helper."""
    path = tmp_path / "plan.json"
    roots = [{"kernel": RHO, "types": "(float64, int64, float64)", "seconds": 1.0},
             {"kernel": "pfseg.levelset.kernels.measures:region_box",
              "types": "(Array(float64, 2, 'C', False, aligned=True),)", "seconds": 1.0}]  # fmt: skip
    path.write_text(json.dumps({"warm_ups": {"w": roots}}))
    return path


def test_a_helper_compiles_its_share_into_the_shared_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))  # the helper's cache; this process keeps its own
    assert pc.precompile(["w"], processes=2, plan_file=_tiny_plan(tmp_path)) == 2
    assert any(cache.rglob("*.nbi")), "the helper wrote no kernel to the cache"
    pc.mark_warm(["w"])
    assert pc.marker("w").exists()
    assert pc.precompile(["w"], processes=2, plan_file=_tiny_plan(tmp_path)) == 0  # ran on this cache already


def test_helpers_past_the_deadline_are_stopped(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    started = []

    def sleeper(*args):
        started.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
        return started[-1]

    monkeypatch.setattr(pc, "_start_helper", sleeper)
    monkeypatch.setattr(pc, "HELPERS_DEADLINE_S", 0.2)
    assert pc.precompile(["w"], processes=2, plan_file=_tiny_plan(tmp_path)) == 2
    assert len(started) == 1 and started[0].poll() is not None  # killed, not left running


def test_a_helper_stops_when_its_parent_is_gone(tmp_path):
    # a parent that starts a helper watching it, then exits at once: the helper must not keep compiling
    code = (
        "import subprocess, sys, os; "
        "p = subprocess.Popen([sys.executable, '-c', 'import time; from pfseg.parent_watch import exit_with_parent; "
        'exit_with_parent(int(__import__("sys").argv[1])); time.sleep(60)\', str(os.getpid())]); '
        "print(p.pid)"
    )
    pid = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and _alive(pid):
        time.sleep(0.1)
    assert not _alive(pid)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by init) counts as gone
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split(") ")[-1].startswith("Z"))


def test_warm_up_compiles_in_parallel_once_per_cache(tmp_path, monkeypatch):
    from pfseg.tracking import TRACKERS
    from pfseg.tracking.warm import warm_up

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # an empty cache for the markers (this process keeps its own)
    started = []
    monkeypatch.setattr(pc, "_start_helper", lambda keys, i, n, plan: started.append((tuple(keys), i, n)))
    config = load_config(overrides=["tracker.workers=2"])
    warm_up(TRACKERS["deform_pfmt"], config)
    assert started == [(("deform_pfmt/" + config.levelset.scheme,), 1, 2)]
    warm_up(TRACKERS["deform_pfmt"], config)  # the marker is there now
    one = load_config(overrides=["tracker.workers=1", "levelset.scheme=sparse"])
    warm_up(TRACKERS["deform_pfmt"], one)  # a batch case given one core starts no helper
    assert len(started) == 1


def test_nothing_runs_on_one_cpu_or_without_a_cache_folder(tmp_path, monkeypatch):
    plan = _tiny_plan(tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert pc.precompile(["w"], processes=1, plan_file=plan) == 0
    monkeypatch.setattr(pc, "usable_cores", lambda: 1)
    assert pc.precompile(["w"], plan_file=plan) == 0
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert pc.marker("w") is None and pc.precompile(["w"], processes=2, plan_file=plan) == 0


# in a fresh process: the planned roots compile (or load) as planned, then the warm-up calls no other kernel
_CURRENT = """
import json
from pfseg import parallel_compile as pc
from pfseg.compile_plan import unplanned_roots
from pfseg.config import load_config
from pfseg.stages import warm_ups
plan = pc.load_plan()
print(json.dumps({key: unplanned_roots(key, plan[key], load_config()) for key in warm_ups(load_config())}))
"""


def test_the_plan_has_every_kernel_every_warm_up_calls():
    """Else run ``python -m pfseg.compile_plan``: a first run would compile the missing kernels on one core."""
    from pfseg.stages import warm_ups

    assert set(warm_ups(load_config())) <= set(pc.load_plan())
    done = subprocess.run([sys.executable, "-c", _CURRENT], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]  # a planned root gone or taking other types
    unplanned = json.loads(done.stdout.strip().splitlines()[-1])
    assert unplanned == {k: [] for k in unplanned}, "kernels the warm-ups call that the plan lacks"
