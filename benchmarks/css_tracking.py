"""Covariance scaled sampling against the state-transition prior in the tracker, at equal particle counts.

    python -m benchmarks.css_tracking [--split heldout] [--kinds a,...,i] [--seeds 1000-1004]
                                      [--particles 16] [--set KEY=VALUE] [--markdown F] [--json F]

Every case of ``benchmarks/robust.py`` (the same generators, seeds and split
rules: tune on ``dev``, report ``heldout``) is tracked twice in this one
process with pfseg's defaults and ``tracker.n_particles``: with
``tracker.proposal: stp`` and ``css``, one right after the other, so the
time ratio is paired against the machine's drift.  Reported per kind: the
mean of the sequences' mean Dice for each proposal, the worst sequence, the
mean difference css - stp and css's time over stp's (summed over the kind's
sequences).  ``--set`` applies to css only (to study its settings).
``make bench-css-tracking`` runs the held-out split.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .cases import load_case, per_frame
from .kinds import GENERATORS
from .markdown import emit
from .robust import SPLITS, case_row, kind_of, parse_seeds, run_pfseg

PROPOSALS = ("stp", "css")


def evaluate(cases, particles, css_overrides=(), seed=0):
    rows = []
    for case in cases:
        frames, truth, keys = load_case(case)
        for proposal in PROPOSALS:
            overrides = [f"tracker.n_particles={particles}", f"tracker.proposal={proposal}"]
            if proposal == "css":
                overrides += list(css_overrides)
            masks, _, seconds, _ = run_pfseg("deform_pfmt", frames, keys, seed, overrides)
            row = case_row(case, kind_of(case), proposal, per_frame(masks, truth), truth, keys, seconds)
            row["seconds"] = seconds * row["frames"]
            rows.append(row)
            print(
                f"{case:24s} {proposal}  mean {row['mean']:.3f}  min {row['min']:.3f}  {row['seconds']:7.1f} s",
                flush=True,
            )
    return rows


def summary(rows):
    """Per kind and over every kind: {kind: {n, stp, css, stp_worst, css_worst, diff, time_ratio}}."""
    out = {}
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    for kind in [*kinds, "all"]:
        rs = [r for r in rows if kind in ("all", r["kind"])]
        by = {p: [r for r in rs if r["method"] == p] for p in PROPOSALS}
        means = {p: np.array([r["mean"] for r in by[p]]) for p in PROPOSALS}
        out[kind] = {
            "n": len(by["stp"]),
            **{p: float(means[p].mean()) for p in PROPOSALS},
            **{f"{p}_worst": float(means[p].min()) for p in PROPOSALS},
            "diff": float((means["css"] - means["stp"]).mean()),
            "time_ratio": sum(r["seconds"] for r in by["css"]) / max(sum(r["seconds"] for r in by["stp"]), 1e-9),
        }
    return out


def markdown(summ, header):
    lines = [
        header,
        "",
        "| kind | n | stp | css | css - stp | worst stp / css | time css / stp |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, s in summ.items():
        lines.append(
            f"| {kind} | {s['n']} | {s['stp']:.3f} | {s['css']:.3f} | {s['diff']:+.3f} | "
            f"{s['stp_worst']:.3f} / {s['css_worst']:.3f} | {s['time_ratio']:.2f}x |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", choices=sorted(SPLITS), default="dev")
    parser.add_argument("--kinds", default=",".join(GENERATORS))
    parser.add_argument("--seeds", default=None, help="seeds instead of the split's, e.g. 1000-1004")
    parser.add_argument("--particles", type=int, default=16)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--markdown", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds) if args.seeds else SPLITS[args.split]
    unknown = [k for k in args.kinds.split(",") if k not in GENERATORS]
    if unknown:
        parser.error(f"unknown kind {unknown[0]!r}; expected one of {', '.join(GENERATORS)}")
    cases = [f"{kind}{s}" for kind in args.kinds.split(",") for s in seeds]
    rows = evaluate(cases, args.particles, args.overrides)
    header = (
        f"split {args.split if not args.seeds else 'seeds ' + args.seeds}, {args.particles} particles; cells: "
        f"mean over the sequences of each one's mean Dice (key frames left out)"
        + (f"; css with {' '.join(args.overrides)}" if args.overrides else "")
    )
    text = markdown(summary(rows), header)
    print()
    emit(text, args.markdown)
    if args.json:
        args.json.write_text(json.dumps({"seeds": seeds, "rows": rows}, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
