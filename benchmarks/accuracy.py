"""Accuracy benchmark: every pfseg method and three scikit-image baselines on the challenge sequences.

    python -m benchmarks.accuracy [--cases a_low_contrast_deform,...] [--methods deform_pfmt,...] [--seed 0]

Prints, per case and method, mean and min Dice over the tracked frames (the
first frame is the given outline and is excluded), the number of lost frames
(Dice < 0.5) and the time per frame.  ``METHOD+smooth`` is the track of METHOD
smoothed offline (``pfseg smooth`` with its defaults), its time the
smoothing's alone. pfseg runs with its defaults (no config
file) except for the method. ``make bench`` runs it and writes the table to
benchmarks/accuracy.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from pfseg.config import load_config
from pfseg.smoothing import smooth_history
from pfseg.tracking import TRACKERS, run_schedule

from .baselines import BASELINES, dice, run_baseline
from .challenges import CASES, make
from .markdown import emit

SMOOTHED = "+smooth"  # a method name with this suffix: the same track, smoothed offline


def run_pfseg(method, frames, first_mask, seed, overrides=()):
    """Tracked masks and the tracker (its particle history feeds the smoother)."""
    config = load_config(overrides=[f"tracker.method={method}", *overrides])
    tracker = TRACKERS[method](config, np.random.default_rng(seed))
    try:
        return run_schedule(tracker, frames, {0: first_mask}).masks, tracker
    finally:
        tracker.close()


def run_smoother(tracker, frames, first_mask, seed, overrides=()):
    config = load_config(overrides=list(overrides))
    sm = config.smoother
    return smooth_history(
        tracker.history, frames.shape[1:], {0: first_mask}, sm.trajectories, sm.method, np.random.default_rng(seed)
    ).masks


def score(masks, truth):
    d = np.array([dice(m, t) for m, t in zip(masks[1:], truth[1:])])
    return {"mean": float(d.mean()), "min": float(d.min()), "lost": int((d < 0.5).sum())}


def evaluate(cases, methods, seed=0, overrides=()):
    rows = []
    for case in cases:
        frames, truth = make(case, seed)
        trackers = {}
        for method in methods:
            t0 = time.perf_counter()
            if method in BASELINES:
                masks = run_baseline(BASELINES[method], frames, {0: truth[0]})
            elif method.endswith(SMOOTHED):
                masks = run_smoother(trackers[method[: -len(SMOOTHED)]], frames, truth[0], seed, overrides)
            else:
                masks, trackers[method] = run_pfseg(method, frames, truth[0], seed, overrides)
            per_frame = (time.perf_counter() - t0) / (len(frames) - 1)
            rows.append({"case": case, "method": method, **score(masks, truth), "s_per_frame": per_frame})
            r = rows[-1]
            print(
                f"{case:24s} {method:20s} mean {r['mean']:.3f}  min {r['min']:.3f}  lost {r['lost']:2d}  "
                f"{1000 * per_frame:7.1f} ms/frame",
                flush=True,
            )
    return rows


def markdown_table(rows, methods):
    cases = list(dict.fromkeys(r["case"] for r in rows))
    lookup = {(r["case"], r["method"]): r for r in rows}
    lines = ["| case | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for case in cases:
        cells = []
        for m in methods:
            r = lookup[(case, m)]
            cells.append(f"{r['mean']:.3f} / {r['min']:.2f} / {r['lost']}")
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    synthetic = [c for c in cases if not c.startswith("mri_")]
    if synthetic:
        means = [np.mean([lookup[(c, m)]["mean"] for c in synthetic]) for m in methods]
        lines.append("| **mean Dice, synthetic (a)-(f)** | " + " | ".join(f"**{v:.3f}**" for v in means) + " |")
    times = [np.mean([lookup[(c, m)]["s_per_frame"] for c in cases]) * 1000 for m in methods]
    lines.append("| ms per frame | " + " | ".join(f"{v:.0f}" for v in times) + " |")
    return "\n".join(lines)


# every particle method is followed by its own track smoothed offline
DEFAULT_METHODS = [m for t in TRACKERS for m in ([t, t + SMOOTHED] if t != "single" else [t])] + list(BASELINES)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument(
        "--methods",
        default=",".join(DEFAULT_METHODS),
        help=f"pfseg methods, baselines, and METHOD{SMOOTHED} for a particle method's track smoothed "
        "(listed after the method)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    methods = args.methods.split(",")
    rows = evaluate(args.cases.split(","), methods, args.seed, args.overrides)
    table = markdown_table(rows, methods)
    print("\nmean Dice / min Dice / lost frames (Dice < 0.5) over every frame but the first (the given outline)\n")
    emit(table, args.markdown)


if __name__ == "__main__":
    main()
