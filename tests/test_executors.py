"""pfseg batch's executors: a Dask LocalCluster and local processes, cases stopped at their time limit."""

import csv
import json

import pytest

from pfseg.executors import TIMEOUT_REASON, core_share, usable_cores

from .helpers import moving_disk_sequence, write_png_folder
from .test_cli import check_outputs, run

# a case that runs for minutes on this tiny sequence: thousands of particles, a thousand steps each
SLOW = "tracker.n_particles=4096;tracker.mt_iterations=1000"


def _manifest(tmp_path, cases):
    frames, _ = moving_disk_sequence(n_frames=4, shape=(36, 40), noise=0.05)
    write_png_folder(tmp_path / "data" / "seq", frames)
    rows = ["input,init,id,set"] + [f'{inp},"circle:16,15,7",{cid},{sets}' for inp, cid, sets in cases]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    return tmp_path / "m.csv"


def _table(out):
    return {r["id"]: r for r in csv.DictReader((out / "batch.csv").read_text().splitlines())}


def test_dask_local_cluster_runs_the_cases_stops_a_slow_one_and_resumes(tmp_path, capsys):
    pytest.importorskip("distributed")
    quick = "tracker.n_particles=4"
    manifest = _manifest(
        tmp_path,
        [
            ("data/seq", "a", quick),
            ("data/missing", "broken", quick),
            ("data/seq", "b", quick),
            ("data/seq", "slow", SLOW),
        ],
    )
    argv = ["batch", manifest, "-o", tmp_path / "out", "--executor", "dask", "--jobs", "2", "--case-timeout", "20"]
    code, out, err = run(argv, capsys)
    assert code == 1, err
    table = _table(tmp_path / "out")
    assert {k: r["status"] for k, r in table.items()} == {"a": "ok", "broken": "failed", "b": "ok", "slow": "failed"}
    assert table["slow"]["reason"] == TIMEOUT_REASON and "does not exist" in table["broken"]["reason"]
    for cid in ("a", "b"):
        check_outputs(tmp_path / "out" / cid, 4)
        config = json.loads((tmp_path / "out" / cid / "report.json").read_text())["config"]
        assert config["tracker"]["workers"] == core_share(2)  # its share of the cores, not all of them
    assert not (tmp_path / "out" / "slow").exists() and not list((tmp_path / "out").glob(".slow.partial-*"))
    # again, without the slow case's limit mattering: the complete cases are skipped
    code, out, err = run([*argv[:-2], "--only", "0"], capsys)
    assert code == 0 and "0 tracked, 1 already complete" in out, out + err


def test_local_processes_stop_a_case_at_its_time_limit_while_the_others_complete(tmp_path, capsys):
    quick = "tracker.n_particles=4"
    manifest = _manifest(tmp_path, [("data/seq", "a", quick), ("data/seq", "slow", SLOW), ("data/seq", "b", quick)])
    code, out, err = run(["batch", manifest, "-o", tmp_path / "out", "--jobs", "2", "--case-timeout", "15"], capsys)
    assert code == 1, err
    table = _table(tmp_path / "out")
    assert [table[k]["status"] for k in ("a", "slow", "b")] == ["ok", "failed", "ok"]
    assert table["slow"]["reason"] == TIMEOUT_REASON and 15 <= float(table["slow"]["seconds"]) < 45
    assert not (tmp_path / "out" / "slow").exists() and not list((tmp_path / "out").glob(".slow.partial-*"))
    assert "[1] slow: failed (timeout)" in err
    # a rerun skips the complete cases whatever the thread share: the number of threads is not in the hash
    code, out, _ = run(["batch", manifest, "-o", tmp_path / "out", "--only", "0"], capsys)
    assert code == 0 and "1 already complete" in out


def test_core_share_never_oversubscribes():
    cores = usable_cores()
    for jobs in range(1, 2 * cores + 2):
        assert core_share(jobs) >= 1 and (core_share(jobs) * jobs <= cores or core_share(jobs) == 1)


def test_batch_refuses_bad_executor_options(tmp_path, capsys):
    manifest = _manifest(tmp_path, [("data/seq", "a", "")])
    for extra, message in [
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler is for --executor dask"),
        (["--case-timeout", "0"], "--case-timeout"),
        (["--case-timeout", "inf"], "--case-timeout"),  # the OS cannot wait that long
        (["--executor", "slurm"], "--executor"),
    ]:
        code, _, err = run(["batch", manifest, "-o", tmp_path / "out", *extra], capsys)
        assert code == 2 and err.startswith("error: ") and message in err and err.count("\n") == 1, err
