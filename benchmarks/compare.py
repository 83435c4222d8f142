"""Compare robust-benchmark runs per kind: did a change move the Dice, and by more than pfseg's own seed noise?

    python -m benchmarks.compare BEFORE.json AFTER.json [--noise SEED1.json] [--method deform_pfmt]

Each file is a ``python -m benchmarks.robust ... --json FILE`` run on the same cases.
Prints, per kind, the mean of the sequences' mean Dice in each run, the change, and how many
sequences have per-frame Dice identical in both (a change that is bit for bit the same leaves
them all so).  ``--noise`` is BEFORE's code run with another ``--seed``: its distance from BEFORE is
how far a kind's mean moves by chance, and a change is flagged only where it moves further than
that and than ``TOLERANCE``.  What the seed noise has measured, with its command and commit, is in
docs/decisions.md ("Did a change move the Dice: seed noise", and "Frame modes").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

# a kind's mean moving less than this is unchanged whatever the noise (the issues' criterion)
TOLERANCE = 0.002


def load_rows(path: Path, method: str) -> dict:
    """``case -> row`` of one run's rows for ``method``."""
    rows = json.loads(Path(path).read_text(encoding="utf-8"))["rows"]
    return {r["case"]: r for r in rows if r["method"] == method}


def per_kind(before: dict, after: dict, noise: dict | None = None) -> list[dict]:
    """One summary per kind over the cases both runs hold (and ``noise``, when given)."""
    cases = [c for c in before if c in after and (noise is None or c in noise)]
    out = []
    for kind in dict.fromkeys(before[c]["kind"] for c in cases):
        ks = [c for c in cases if before[c]["kind"] == kind]
        a = float(np.mean([before[c]["mean"] for c in ks]))
        b = float(np.mean([after[c]["mean"] for c in ks]))
        same = sum(np.array_equal(np.asarray(before[c]["dice"]), np.asarray(after[c]["dice"])) for c in ks)
        row = {"kind": kind, "n": len(ks), "before": a, "after": b, "change": b - a, "identical": int(same)}
        if noise is not None:
            row["noise"] = abs(float(np.mean([noise[c]["mean"] for c in ks])) - a)
        row["flag"] = abs(b - a) > max(TOLERANCE, row.get("noise", 0.0))
        out.append(row)
    return out


def table(rows: list[dict]) -> str:
    noise = any("noise" in r for r in rows)
    lines = [
        "| kind | n | before | after | change | identical sequences |"
        + (" seed noise |" if noise else "")
        + " moved |",
        "|---|---|---|---|---|---|" + ("---|" if noise else "") + "---|",
    ]
    for r in rows:
        cells = [r["kind"], str(r["n"]), f"{r['before']:.4f}", f"{r['after']:.4f}", f"{r['change']:+.4f}"]
        cells.append(f"{r['identical']} of {r['n']}")
        if noise:
            cells.append(f"{r['noise']:.4f}")
        cells.append("yes" if r["flag"] else "no")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--noise", type=Path, default=None, help="BEFORE's code run with another --seed")
    parser.add_argument("--method", default="deform_pfmt")
    args = parser.parse_args(argv)
    before, after = load_rows(args.before, args.method), load_rows(args.after, args.method)
    noise = load_rows(args.noise, args.method) if args.noise else None
    rows = per_kind(before, after, noise)
    if not rows:
        parser.error(f"the runs share no case of method {args.method!r}")
    print(table(rows))


if __name__ == "__main__":
    main()
