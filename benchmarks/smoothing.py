"""Smoothing benchmark: what ``pfseg smooth`` adds to a track, with and without the Metropolis-Hastings moves.

    python -m benchmarks.smoothing [--split dev|heldout] [--kinds c,a:1000-1004,...,real] [--seeds 1000-1019]
                                   [--sweeps 0,2] [--trajectories 32] [--markdown FILE] [--json FILE]

Each case (a robust-benchmark sequence, ``benchmarks/robust.py``, or a real
structure) is tracked once with pfseg's defaults (``deform_pfmt``), then
smoothed from that one track with ``smoother.moves`` = each of ``--sweeps``
(0 is backward simulation alone) and ``--trajectories`` draws (32), every
other setting the default.
``--kinds`` takes ``KIND`` (the ``--seeds``, by default the split's) or
``KIND:SEEDS`` (e.g. ``a:1000-1004``: fewer seeds for the kinds whose
question is only whether smoothing costs anything).
Reported per kind: the mean Dice over every tracked frame (key frames left
out) of the track and of each smoothing, the worst case's difference to the
track, and for kind (c) the mean over its outlier frames (the frames the
generator corrupted, each kind of corruption apart).  Times are the
smoothing's seconds as a ratio of the tracking's, in the same process.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from .anatomy import real_case_names
from .cases import load_case, per_frame
from .kinds import make_sequence
from .markdown import emit
from .robust import SPLITS, parse_seeds

DEFAULT_KINDS = "c"
# R of every smoothing: with moves 32 draws match 100 on development outlier sequences at a third of the cost,
# and without them 32 match 100 too (0.9661 against 0.9662, seeds 0, 1, 3, 4 of kind c)
TRAJECTORIES = 32


def run_case(case, sweeps, trajectories, halfway_pull=0.0):
    """One case: the track's and each smoothing's per-frame Dice, and their seconds."""
    from pfseg.config import load_config
    from pfseg.stages import smooth_tracked
    from pfseg.tracking import TRACKERS, run_schedule

    frames, truth, keys = load_case(case)
    config = load_config(overrides=["tracker.method=deform_pfmt"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    t0 = time.perf_counter()
    try:
        result = run_schedule(tracker, frames, keys)
    finally:
        tracker.close()
    row = {"case": case, "track_s": time.perf_counter() - t0, "keys": sorted(int(k) for k in keys)}
    row["dice"] = {"track": per_frame(result.masks, truth).round(4).tolist()}
    for n in sweeps:
        smoother = replace(config.smoother, moves=n, trajectories=trajectories, halfway_pull=halfway_pull)
        t1 = time.perf_counter()
        smoothed = smooth_tracked(tracker.history, result.masks, keys, smoother, frames, config)
        row[f"smooth_s_{n}"] = time.perf_counter() - t1
        row["dice"][f"moves_{n}"] = per_frame(smoothed.masks, truth).round(4).tolist()
        row[f"acceptance_{n}"] = (smoothed.moves or {}).get("acceptance", 0.0)
    if case not in real_case_names():
        row["outliers"] = make_sequence(case[0], int(case[1:])).params.get("outliers")
    return row


def kind_of(case):
    return "real" if case in real_case_names() else case[0]


def _frames(row, which="tracked"):
    n = len(row["dice"]["track"])
    keep = np.ones(n, bool)
    keep[row["keys"]] = False
    if which != "tracked":
        outliers = row.get("outliers") or [None] * n
        keep &= np.array([o is not None and (which == "outlier" or o == which) for o in outliers])
    return keep


def summary(rows, sweeps):
    """Per kind (and per real case, and kind c's outlier frames): the means of the track and of each smoothing."""
    groups = {}
    for r in rows:
        groups.setdefault(kind_of(r["case"]), []).append((r, "tracked"))
        if kind_of(r["case"]) == "real":
            groups.setdefault(f"real: {r['case']}", []).append((r, "tracked"))
        if r.get("outliers"):
            groups.setdefault("c: outlier frames", []).append((r, "outlier"))
            for o in ("blob", "hole", "noise", "jump"):
                groups.setdefault(f"c: {o} frames", []).append((r, o))
    out = {}
    for name, members in groups.items():
        members = [(r, w) for r, w in members if _frames(r, w).any()]
        if not members:
            continue
        cols = ["track", *[f"moves_{n}" for n in sweeps]]
        means = {c: np.array([np.mean(np.array(r["dice"][c])[_frames(r, w)]) for r, w in members]) for c in cols}
        out[name] = {
            "n": len(members),
            **{c: float(means[c].mean()) for c in cols},
            **{f"worst_{c}": float((means[c] - means["track"]).min()) for c in cols[1:]},
            **{f"ratio_{n}": float(np.mean([r[f"smooth_s_{n}"] / r["track_s"] for r, _ in members])) for n in sweeps},
        }
    return out


def markdown(rows, sweeps, split):
    s = summary(rows, sweeps)
    head = " | ".join(f"moves {n}" for n in sweeps)
    lines = [
        f"split {split}; cells: mean Dice over the cases (worst case's difference to the track); "
        "time: smoothing / tracking seconds, same process",
        "",
        f"| cases | n | track | {head} | time |",
        "|---|---|---|" + "---|" * len(sweeps) + "---|",
    ]
    for name, g in s.items():
        cells = " | ".join(f"{g[f'moves_{n}']:.4f} ({g[f'worst_moves_{n}']:+.4f})" for n in sweeps)
        times = " / ".join(f"{g[f'ratio_{n}']:.2f}x" for n in sweeps)
        lines.append(f"| {name} | {g['n']} | {g['track']:.4f} | {cells} | {times} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--split", choices=list(SPLITS), default="heldout")
    p.add_argument("--kinds", default=DEFAULT_KINDS, help="comma-separated kinds a-i and/or real")
    p.add_argument("--seeds", default=None, help="e.g. 1000-1019 (default: the split's seeds)")
    p.add_argument("--sweeps", default="0,2", help="smoother.moves values to compare")
    p.add_argument("--trajectories", type=int, default=TRAJECTORIES, help="smoother.trajectories of every smoothing")
    p.add_argument("--halfway-pull", type=float, default=0.0, help="smoother.halfway_pull of every smoothing")
    p.add_argument("--markdown")
    p.add_argument("--json")
    args = p.parse_args(argv)
    seeds = parse_seeds(args.seeds) if args.seeds else SPLITS[args.split]
    sweeps = [int(x) for x in args.sweeps.split(",")]
    cases = []
    for item in args.kinds.split(","):
        kind, _, own = item.partition(":")
        cases += real_case_names() if kind == "real" else [f"{kind}{s}" for s in (parse_seeds(own) if own else seeds)]
    rows = []
    for case in cases:
        rows.append(run_case(case, sweeps, args.trajectories, args.halfway_pull))
        r = rows[-1]
        keep = _frames(r)
        cells = "  ".join(f"{k} {np.mean(np.array(v)[keep]):.4f}" for k, v in r["dice"].items())
        print(f"{case:24s} {cells}  track {r['track_s']:.1f} s", flush=True)
        if args.json:  # after every case, so a long run's rows are kept if it is stopped
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(rows, f)
    text = markdown(rows, sweeps, args.split)
    emit(text, args.markdown)


if __name__ == "__main__":
    main()
