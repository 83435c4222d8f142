"""Many studies in one command: a manifest of cases, worker processes, a summary, resumable.

A manifest (CSV with a header, or YAML: a list of mappings) lists cases:
``input`` and ``init`` (paths relative to the manifest's folder), optional
``id`` (the case's output folder name; default the input's name) and
optional per-case config overrides (``set``: ``section.key=value`` items,
separated by ``;`` in a CSV).  Each case is tracked into ``OUT/<id>/``
exactly as ``pfseg track`` would; a failing case is recorded with its
error and the batch goes on.  Each case's outcome is kept in
``OUT/.status/<index>.json``; ``OUT/batch.json`` and ``OUT/batch.csv``
summarise them all and are rebuilt (atomically) by every run, so SLURM-style
``--only INDEX`` tasks never write the same file at once.  A case whose
output is complete for the same resolved config, input, init and seed
(``config_hash`` in its report) is skipped unless ``--force``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from pathlib import Path

import yaml

from .case import SUMMARY_FIELDS, Case, case_row
from .config import load_config
from .errors import PfsegError
from .init import spec_path
from .io.html_report import batch_page
from .io.writers import umasked


def _resolve(base: Path, value: str) -> str:
    """A manifest path relative to the manifest's folder; init specs that are not paths stay as they are."""
    if spec_path(value) is None:
        return value
    p = Path(value)
    # absolute, so that a case hashes the same whichever folder the batch is started from
    return str(p if p.is_absolute() else base.resolve() / p)


def read_manifest(path) -> list:
    """The cases of a CSV or YAML manifest, validated (clear errors naming the row)."""
    path = Path(path)
    if not path.is_file():
        raise PfsegError(f"manifest {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a spreadsheet's "CSV UTF-8" starts with a BOM
    except (OSError, UnicodeDecodeError) as exc:
        raise PfsegError(f"cannot read manifest {str(path)!r}: {exc}") from None
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            rows = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise PfsegError(f"manifest {str(path)!r} is not valid YAML: {' '.join(str(exc).split())}") from None
        if not isinstance(rows, list):
            raise PfsegError(f"manifest {str(path)!r}: expected a list of cases, got {type(rows).__name__}")
    elif path.suffix.lower() == ".csv":
        rows = _csv_rows(path, text)
    else:
        raise PfsegError(f"manifest {str(path)!r}: expected a .csv or .yaml file")
    if not rows:
        raise PfsegError(f"manifest {str(path)!r} lists no cases")
    cases, ids = [], set()
    for k, row in enumerate(rows):
        where = f"manifest {path.name}, case {k}"
        if not isinstance(row, dict):
            raise PfsegError(f"{where}: expected a mapping with input and init, got {row!r}")
        unknown = set(row) - {"input", "init", "id", "set", "labels"}
        if unknown:
            raise PfsegError(f"{where}: unknown field(s) {sorted(unknown)}; allowed: input, init, id, set, labels")
        if not row.get("input") or not row.get("init"):
            raise PfsegError(f"{where}: needs both input and init")
        sets = row.get("set") or ()
        if isinstance(sets, str):
            sets = [s.strip() for s in sets.split(";") if s.strip()]
        elif isinstance(sets, dict):
            sets = [f"{key}={value}" for key, value in sets.items()]
        case_id = str(row.get("id") or f"{k:03d}_{Path(str(row['input'])).name.split('.')[0]}")
        if "/" in case_id or case_id.startswith(".") or case_id in ids:
            raise PfsegError(f"{where}: id {case_id!r} must be unique, without '/', not starting with '.'")
        ids.add(case_id)
        cases.append(
            Case(
                k,
                case_id,
                _resolve(path.parent, str(row["input"])),
                _resolve(path.parent, str(row["init"])),
                tuple(str(s) for s in sets),
                _resolve(path.parent, str(row["labels"])) if row.get("labels") else None,
            )
        )
    return cases


def _csv_rows(path: Path, text: str) -> list:
    """The rows of a CSV manifest, whose first line must name its columns; a row longer than it is refused."""
    reader = csv.DictReader(text.splitlines(), skipinitialspace=True)  # "input, init" too
    header = reader.fieldnames or []
    if header and not {"input", "init"} <= set(header):
        raise PfsegError(
            f"manifest {str(path)!r}: the first line must name the columns (input,init and optionally id,set,labels), "
            f"got {header}"
        )
    rows = list(reader)
    for k, row in enumerate(rows):
        if None in row:
            raise PfsegError(
                f"manifest {path.name}, case {k}: more values than the {len(header)} columns of the first line; "
                'quote a value that holds commas, e.g. "circle:120,96,15"'
            )
    return rows


def _write_atomic(path: Path, text: str):
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    with contextlib.suppress(OSError):  # readable as a plain open() makes it, not 0600; best effort (CIFS)
        os.chmod(tmp, umasked(0o666))
    os.replace(tmp, path)


def _write_summary(out: Path, cases: list) -> list:
    rows = []
    for case in cases:
        status = out / ".status" / f"{case.index}.json"
        if status.is_file():
            rows.append(json.loads(status.read_text(encoding="utf-8")))
        else:
            rows.append(case_row(case, "not run"))
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "skipped", "failed", "not run")}
    _write_atomic(out / "batch.json", json.dumps({"cases": rows, "counts": counts}, indent=1) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({**r, "suspect_frames": " ".join(str(t) for t in r.get("suspect_frames") or [])})
    lines = buf.getvalue()
    _write_atomic(out / "batch.csv", lines)
    _write_atomic(out / "index.html", batch_page(out, rows))
    return rows


def _check_batch_output(out: Path) -> None:
    """Refuse an output that is a file or holds something other than an earlier batch.

    A batch resumes into its own folder, so an existing one is fine when it
    is empty or has a batch's ``.status/``; anything else (a track output, a
    data folder) would get the cases' folders mixed into it. A case whose
    own folder ``OUT/<id>`` holds its input fails alone (:func:`pfseg.pipeline.track`
    refuses to replace it).
    """
    if out.exists() and not out.is_dir():
        raise PfsegError(f"output {str(out)!r} exists and is not a folder; choose another -o")
    # hidden entries are left out: a batch killed in its first case leaves only a case's .partial folder
    shown = out.is_dir() and any(not entry.name.startswith(".") for entry in out.iterdir())
    if shown and not (out / ".status").is_dir():
        raise PfsegError(
            f"output folder {str(out)!r} is not empty and holds no earlier batch; choose another -o "
            "(a batch resumes only into its own folder)"
        )


def run_batch(
    manifest, out, jobs=1, config_path=None, overrides=(), seed=0, force=False, only=None, progress=None,
    executor="local", scheduler=None, case_timeout=None,
) -> dict:  # fmt: skip
    """Track every case of ``manifest`` (or only case ``only``) into ``out``; returns the summary counts and rows.

    ``executor`` is one of :data:`pfseg.executors.EXECUTORS`: ``local`` runs ``jobs`` cases at once in
    this machine's processes, ``dask`` runs them as tasks on the Dask cluster at ``scheduler`` (or a
    LocalCluster of ``jobs`` workers); ``case_timeout`` stops a case after that many seconds.
    """
    from .executors import EXECUTORS, MAX_CASE_TIMEOUT, require_dask, run_dask, run_local

    if executor not in EXECUTORS:
        raise PfsegError(f"--executor {executor!r}: expected one of {', '.join(EXECUTORS)}")
    if executor == "dask":
        require_dask()
    if case_timeout is not None and not 0 < case_timeout <= MAX_CASE_TIMEOUT:
        raise PfsegError(f"--case-timeout {case_timeout}: expected seconds above 0, at most {MAX_CASE_TIMEOUT:g}")
    if scheduler and executor != "dask":
        raise PfsegError("--scheduler is for --executor dask")
    cases = read_manifest(manifest)
    load_config(config_path, list(overrides))  # a bad config fails the whole batch at once, before any work
    if only is not None:
        if not 0 <= only < len(cases):
            raise PfsegError(f"--only {only}: the manifest has cases 0..{len(cases) - 1}")
        todo = [cases[only]]
    else:
        todo = cases
    out = Path(out)
    _check_batch_output(out)
    args = (str(out), config_path, tuple(overrides), seed, force)

    def on_row(row):  # .status/ is made with the first case's row: a batch refused before any leaves nothing
        (out / ".status").mkdir(parents=True, exist_ok=True)
        _write_atomic(out / ".status" / f"{row['index']}.json", json.dumps(row) + "\n")
        if progress:
            progress(row)

    if executor == "dask":
        run_dask(todo, args, jobs, case_timeout, on_row, scheduler)
    else:
        run_local(todo, args, jobs, case_timeout, on_row)
    out.mkdir(parents=True, exist_ok=True)
    rows = _write_summary(out, cases)
    ran = {c.index for c in todo}
    return {
        "rows": rows,
        "ran": sorted(ran),
        "failed": [r for r in rows if r["index"] in ran and r["status"] == "failed"],
    }
