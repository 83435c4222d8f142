"""Where a batch's cases run: local worker processes or a Dask cluster, each case within its time limit.

Every executor takes the cases to run and calls ``on_row`` with each
case's summary row as it ends (in the batch's own process, which writes
the status files, so both executors keep the same folders, status files,
resume rule and exit status).  A case with a time limit runs in a process
of its own (``python -m pfseg.executors``) that is killed at the limit;
its temporary output folder is then removed and it is recorded as failed
with the reason ``timeout``.  The limit counts from that process's start
(imports and numba's cache load included, about 2 s).

Each case's tracker gets its share of the machine's cores (``tracker.workers``
when the config leaves it at 0): two cases at once on two cores run one
thread each, not two.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from .cores import usable_cores
from .errors import PfsegError
from .parent_watch import exit_with_parent

EXECUTORS = ("local", "dask")
# the longest --case-timeout (about 11.6 days): the OS's poll cannot wait longer than a few weeks
MAX_CASE_TIMEOUT = 1e6
# the reason a case stopped at its time limit is recorded with
TIMEOUT_REASON = "timeout"
_ROW_MARK = "PFSEG_CASE_ROW "
# the prefix of the TMPDIR each case's process gets (removed with the case)
_SCRATCH_PREFIX = "pfseg-case-"
# the environment variable that tells a case's process which process started it
_PARENT_ENV = "PFSEG_CASE_PARENT"
# a case's process checks this often (s) whether the process that started it is still there
_PARENT_POLL = 1.0
# the case processes running now (run_limited's children), so an interrupted batch can stop them; once
# _STOPPING is set (under the lock) a child started meanwhile is killed at once
_LIVE: set = set()
_LIVE_LOCK = threading.Lock()
_STOPPING = threading.Event()


def core_share(jobs: int) -> int:
    """Threads for each of ``jobs`` cases run at once on this machine (at least 1)."""
    return max(1, usable_cores() // max(1, jobs))


# what every case of a batch is run with after the case itself (pfseg.case.run_case): the output root, the
# config file, the --set overrides, the seed and whether to track a complete case again
CaseArgs = tuple[str, Any, Any, int, bool]


def failed_row(case, reason: str, seconds: float) -> dict:
    """The summary row of a case that ended without a result of its own."""
    from .case import case_row

    return case_row(case, "failed", reason, round(seconds, 3))


def run_limited(case, args: CaseArgs, timeout: float | None, threads: int | None) -> dict:
    """:func:`pfseg.case.run_case` of ``case``, stopped after ``timeout`` seconds (None: no limit).

    With a limit the case runs in a child process (a plain subprocess, so a
    daemonic Dask worker may start it too) that prints its row; at the limit,
    or when this process is interrupted, it is killed and its temporary
    output and its own TMPDIR (where a ``.nii.gz`` is unpacked) are removed.
    """
    from .case import run_case

    if timeout is None:
        return run_case(case, *args, threads=threads)
    t0 = time.perf_counter()
    out_root, config_path, overrides, seed, force = args
    doc = {"case": dataclasses.asdict(case), "threads": threads,
           "args": [str(out_root), None if config_path is None else str(config_path), list(overrides), seed, force]}  # fmt: skip
    scratch = tempfile.mkdtemp(prefix=_SCRATCH_PREFIX)
    child = subprocess.Popen(
        [sys.executable, "-m", "pfseg.executors"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env={**os.environ, "TMPDIR": scratch, _PARENT_ENV: str(os.getpid())},
    )  # fmt: skip
    with _LIVE_LOCK:
        _LIVE.add(child)
        if _STOPPING.is_set():
            child.kill()
    try:
        out, err = child.communicate(json.dumps(doc), timeout=timeout)
    except BaseException as exc:  # the limit, or this process interrupted: the case goes with it
        child.kill()
        child.communicate()
        from .io.writers import remove_stale_partials  # (the CLI imports this module for its choices only)

        # the killed process's temporary folder (.<id>.partial-<pid>-*) is stale now
        remove_stale_partials(Path(out_root) / case.id)
        if not isinstance(exc, subprocess.TimeoutExpired):
            raise
        return failed_row(case, TIMEOUT_REASON, time.perf_counter() - t0)
    finally:
        with _LIVE_LOCK:
            _LIVE.discard(child)
        shutil.rmtree(scratch, ignore_errors=True)
    rows = [line[len(_ROW_MARK) :] for line in out.splitlines() if line.startswith(_ROW_MARK)]
    if not rows:
        last = (err.strip().splitlines() or [f"exit status {child.returncode}"])[-1]
        return failed_row(case, f"internal error: the case's process ended: {last}", time.perf_counter() - t0)
    return json.loads(rows[-1])


def run_local(todo: list, args: CaseArgs, jobs: int, timeout: float | None, on_row) -> None:
    """The cases in this machine's processes, ``jobs`` at once."""
    from .case import run_case

    threads = core_share(min(jobs, len(todo)))
    if jobs <= 1 or len(todo) <= 1:
        for case in todo:
            on_row(run_limited(case, args, timeout, threads))
        return
    if timeout is not None:
        _run_threads(todo, args, jobs, timeout, threads, on_row)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a fresh interpreter per worker, never a fork of a process holding threads and numba state
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(run_case, case, *args, threads=threads) for case in todo]
        for case, future in zip(todo, futures):
            try:
                row = future.result()
            except Exception as exc:  # its worker died (out of memory, a crash): that case fails, the rest go on
                row = failed_row(case, f"internal error: the worker process died: {type(exc).__name__}", 0.0)
            on_row(row)
    except BaseException:
        # interrupted (Ctrl-C, SIGTERM): stop the workers now rather than wait for their cases; what they
        # leave is a hidden partial folder, removed by the next run into the same case
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _run_threads(todo, args, jobs, timeout, threads, on_row):
    """The cases with a time limit, ``jobs`` at once: each thread waits on its case's own process.

    Interrupted, the queued cases are dropped and the running ones' processes
    killed before the interrupt goes on.
    """
    from concurrent.futures import ThreadPoolExecutor

    def one(case):
        if _STOPPING.is_set():
            return None
        return run_limited(case, args, timeout, threads)

    pool = ThreadPoolExecutor(max_workers=jobs)
    try:
        for future in [pool.submit(one, case) for case in todo]:
            row = future.result()
            if row is not None:
                on_row(row)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        with _LIVE_LOCK:  # the running cases' processes: their threads are blocked waiting on them
            _STOPPING.set()
            for child in _LIVE:
                child.kill()
        raise
    pool.shutdown()


def _dask_case(case, args, timeout, threads):
    """A case as a Dask task; ``threads`` None: the worker's cores shared among its task threads."""
    if threads is None:
        from distributed import get_worker

        threads = core_share(get_worker().state.nthreads)
    return run_limited(case, args, timeout, threads)


def require_dask() -> None:
    """A PfsegError when dask.distributed is not installed: checked before a batch writes anything."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise PfsegError("--executor dask needs dask.distributed: pip install 'pfseg[dask]'") from exc


def run_dask(todo: list, args: tuple, jobs: int, timeout: float | None, on_row, scheduler: str | None) -> None:
    """The cases as tasks on the Dask cluster at ``scheduler``, or on a LocalCluster of ``jobs`` workers."""
    require_dask()
    from distributed import Client, LocalCluster, as_completed

    cluster = client = None
    try:
        if scheduler:
            client, threads = Client(scheduler, timeout="30s"), None
        else:
            # one single-threaded worker process per job, the case's tracker the job's share of the cores; no
            # memory limit per worker (dask's default splits the machine's memory, and killed cases that fit)
            import dask

            # a case whose worker died is failed, not run again (it would die again, or write twice)
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                                       memory_limit=0)  # fmt: skip
            client, threads = Client(cluster), core_share(jobs)
    except Exception as exc:
        if cluster is not None:
            cluster.close()
        where = (
            f"--scheduler {scheduler}: cannot reach the Dask scheduler" if scheduler else "cannot start a LocalCluster"
        )
        raise PfsegError(f"{where} ({type(exc).__name__}: {exc})") from exc
    # a worker elsewhere reads and writes the same files: paths it cannot take relative to this folder
    out_root, config_path, overrides, seed, force = args
    config_path = None if config_path is None else str(Path(config_path).resolve())
    args = (str(Path(out_root).resolve()), config_path, overrides, seed, force)
    given = {c.index: c.input for c in todo}  # the summary keeps the manifest's paths
    todo = [dataclasses.replace(c, input=os.path.abspath(c.input), init=_absolute_init(c.init)) for c in todo]
    run_id = uuid.uuid4().hex[:12]
    futures: dict = {}
    try:
        futures = {
            client.submit(_dask_case, case, args, timeout, threads, key=f"pfseg-case-{run_id}-{case.index}",
                          retries=0): case
            for case in todo
        }  # fmt: skip
        for future in as_completed(futures):
            case = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # a worker lost (killed, out of memory): that case fails, the batch goes on
                row = failed_row(case, f"internal error: dask: {type(exc).__name__}: {exc}", 0.0)
            on_row({**row, "input": given[case.index]})
    except BaseException:
        # interrupted: the queued tasks are dropped; on a LocalCluster closing it ends the running ones, on a
        # remote cluster a case already running goes on to its end or its time limit
        client.cancel(list(futures), force=True)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _absolute_init(spec: str) -> str:
    """An ``--init`` that is a path made absolute; the specs that are not (``circle:``, ``box:``, ``auto``) stay."""
    return spec if spec == "auto" or ":" in spec else os.path.abspath(spec)


def _remove_scratch() -> None:
    """Remove this case process's TMPDIR if it is the folder run_limited made for this case only."""
    scratch = os.environ.get("TMPDIR", "")
    if Path(scratch).name.startswith(_SCRATCH_PREFIX):
        shutil.rmtree(scratch, ignore_errors=True)


def _child_main() -> None:
    """``python -m pfseg.executors``: one case from the JSON on stdin; its row printed after a marker."""
    # a Dask worker killed, a batch stopped: the case ends and its TMPDIR goes; the parent comes from the
    # environment, so one gone before this process got here is noticed too
    exit_with_parent(int(os.environ.get(_PARENT_ENV, os.getppid())), _remove_scratch, _PARENT_POLL)
    from .case import Case, run_case

    doc = json.loads(sys.stdin.read())
    case = Case(**{**doc["case"], "overrides": tuple(doc["case"]["overrides"])})
    out_root, config_path, overrides, seed, force = doc["args"]
    row = run_case(case, out_root, config_path, tuple(overrides), seed, force, threads=doc["threads"])
    print(_ROW_MARK + json.dumps(row), flush=True)


if __name__ == "__main__":
    _child_main()
