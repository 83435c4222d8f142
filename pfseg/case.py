"""One case of a batch: what it is, its summary row, and its run (the leaf the batch and its executors share).

A case runs in the batch's own process, in a worker process, or in a child
process at a time limit (:mod:`pfseg.executors`); each imports this module
and nothing of the batch around it.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .config import load_config
from .errors import PfsegError
from .init import several_objects
from .reports import config_hash, hashed_init, inputs_fingerprint

SUMMARY_FIELDS = (
    "index",
    "id",
    "input",
    "status",
    "reason",
    "frames",
    "mean_confidence",
    "suspect_frames",
    "seconds",
    "output",
)


@dataclass(frozen=True)
class Case:
    index: int
    id: str
    input: str
    init: str
    overrides: tuple
    labels: str | None = None  # --labels: names of a labelled init's objects


def _complete(out: Path, digest: str, fingerprint: str) -> bool:
    """Whether ``out`` holds this case's track: the same config hash and, where recorded, the same input files."""
    report = out / "report.json"
    if not report.is_file():
        return False
    try:
        doc = json.loads(report.read_text(encoding="utf-8"))
    except ValueError:
        return False
    # a report from before inputs_fingerprint was recorded is judged by its config hash alone
    same_files = doc.get("inputs_fingerprint", fingerprint) == fingerprint
    return doc.get("config_hash") == digest and same_files and (out / "masks").is_dir()


def case_row(case: Case, status: str, reason: str = "", seconds: float | None = None) -> dict:
    """A case's summary row (the keys of ``SUMMARY_FIELDS``) before anything of its track is known."""
    return {
        "index": case.index, "id": case.id, "input": case.input, "status": status, "reason": reason,
        "frames": None, "mean_confidence": None, "suspect_frames": None, "seconds": seconds, "output": case.id,
    }  # fmt: skip


def run_case(case: Case, out_root: str, config_path, overrides, seed, force, threads=None) -> dict:
    """Track one case into ``out_root/<id>``; never raises: the outcome is a summary row.

    ``threads``: the tracker's threads when the config leaves ``tracker.workers`` at 0 (all cores), so
    cases run side by side share the cores (the number of threads does not change a track).
    """
    from dataclasses import replace

    from .pipeline import track  # here too: a spawned worker imports what it needs

    out = Path(out_root) / case.id
    row = case_row(case, "failed", seconds=0.0)
    t0 = time.perf_counter()
    try:
        config = load_config(config_path, [*overrides, *case.overrides])
        if threads and config.tracker.workers == 0:
            config = replace(config, tracker=replace(config.tracker, workers=int(threads)))
        # the names file makes a labelled case what it is; a case of one object ignores it (pipeline.track)
        labels = case.labels if several_objects(case.init, config.init.labels) else None
        digest = config_hash(config, case.input, hashed_init(case.init, labels), seed)
        if not force and _complete(out, digest, inputs_fingerprint(case.input, case.init, labels)):
            doc = json.loads((out / "report.json").read_text(encoding="utf-8"))
            row.update(summary(doc), status="skipped", reason="complete for this config and these files")
            return row
        report = track(
            case.input,
            case.init,
            out,
            config,
            seed=seed,
            overwrite=True,
            command=f"pfseg batch (case {case.index})",
            labels=case.labels,
        )
        row.update(summary(report), status="ok")
    except PfsegError as exc:
        row["reason"] = "error: " + " ".join(str(exc).split())
    except Exception as exc:  # an internal failure of one case must not stop the batch
        row["reason"] = f"internal error: {type(exc).__name__}: {' '.join(str(exc).split())}"
        row["traceback"] = traceback.format_exc(limit=5)
    row["seconds"] = round(time.perf_counter() - t0, 3)
    return row


def summary(report: dict) -> dict:
    """A track report's numbers in a summary row."""
    conf = [f["confidence"] for f in report.get("frames", []) if f.get("confidence") is not None]
    return {
        "frames": len(report.get("frames", [])),
        "mean_confidence": round(sum(conf) / len(conf), 4) if conf else None,
        "suspect_frames": report.get("suspect_frames", []),
    }
