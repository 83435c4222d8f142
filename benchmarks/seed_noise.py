"""Seed noise: how far pfseg's own sampling moves each kind's mean Dice, the same code run with several ``--seed``.

    python -m benchmarks.seed_noise [--split heldout] [--kinds a,b,...,real] [--pfseg-seeds 0,1,2]
                                    [--runs DIR] [--markdown FILE]

A change to pfseg that is not bit for bit the same moves every kind's mean
by chance; a criterion "not lower than today's by more than its seed noise"
needs that chance measured on the same cases.  This runs ``deform_pfmt``
with its defaults on the robust benchmark's cases (:mod:`benchmarks.robust`)
once per pfseg seed, case by case with every seed in turn, and writes per
kind: the mean at each seed, the noise (the largest difference between two
seeds' means), the lost share at each seed and the worst sequence.

Every (case, seed) row is appended to ``DIR/<code>/rows.jsonl`` as soon as
it is measured, ``<code>`` a hash of pfseg's sources and of the benchmark
code that makes the cases: an interrupted run resumes where it stopped, and
a changed pfseg starts a folder of its own.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from .anatomy import real_case_names
from .cases import code_hash
from .kinds import GENERATORS
from .markdown import emit
from .robust import SPLITS, evaluate, kind_of, parse_seeds, summarise

ROOT = Path(__file__).resolve().parents[1]
METHOD = "deform_pfmt"


def pfseg_hash() -> str:
    """Of pfseg's sources and the benchmark's case code: rows measured on other code are not reused."""
    h = hashlib.sha256(code_hash().encode())
    for path in sorted((ROOT / "pfseg").rglob("*.py")):
        h.update(path.relative_to(ROOT).as_posix().encode())
        h.update(path.read_bytes())
    h.update((Path(__file__).parent / "robust.py").read_bytes())
    return h.hexdigest()[:12]


def measured(cases, seeds, folder: Path) -> list[dict]:
    """Every (case, seed) row, from ``folder/rows.jsonl`` or run and appended there."""
    folder.mkdir(parents=True, exist_ok=True)
    store = folder / "rows.jsonl"
    rows = [json.loads(line) for line in store.read_text(encoding="utf-8").splitlines()] if store.exists() else []
    done = {(r["case"], r["seed"]) for r in rows}
    for case in cases:
        for seed in seeds:
            if (case, seed) in done:
                continue
            (row,) = evaluate([case], [METHOD], seed=seed)
            row = {k: v for k, v in row.items() if k != "features"} | {"seed": seed}
            with open(store, "a", encoding="utf-8") as f:
                f.write(json.dumps(row) + "\n")
            rows.append(row)
    return [r for r in rows if r["case"] in set(cases) and r["seed"] in set(seeds)]


def markdown(rows, seeds, header) -> str:
    """The table: per kind, the mean at each seed, the noise, the lost share at each seed, the worst sequence."""
    seed_cols = " | ".join(f"--seed {s}" for s in seeds)
    lines = [header, "", f"| kind | n | {seed_cols} | noise (largest difference) | lost, per seed | worst sequence |",
             "|---|---|" + "---|" * len(seeds) + "---|---|---|"]  # fmt: skip
    for kind in dict.fromkeys(r["kind"] for r in rows):
        per_seed = []
        for s in seeds:
            rs = [r for r in rows if r["kind"] == kind and r["seed"] == s]
            per_seed.append(summarise(rs, lambda r: r["kind"])[(kind, METHOD)])
        n = {p["n"] for p in per_seed}
        if len(n) != 1:  # an interrupted run: this kind is not measured at every seed yet
            continue
        means = np.array([p["mean"] for p in per_seed])
        cells = [f"{m:.4f}" for m in means]
        lost = " / ".join(f"{100 * p['lost']:.1f} %" for p in per_seed)
        worst = " / ".join(f"{p['worst']:.3f}" for p in per_seed)
        lines.append(
            f"| {kind} | {n.pop()} | " + " | ".join(cells) + f" | {means.max() - means.min():.4f} | {lost} | {worst} |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", choices=sorted(SPLITS), default="heldout")
    parser.add_argument("--kinds", default=",".join([*GENERATORS, "real"]))
    parser.add_argument("--pfseg-seeds", default="0,1,2", help="pfseg's --seed values, e.g. 0-2")
    parser.add_argument("--runs", type=Path, default=Path(__file__).parent / ".cache" / "seed_noise")
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    cases = []
    for kind in args.kinds.split(","):
        if kind == "real":
            cases += real_case_names()
        elif kind in GENERATORS:
            cases += [f"{kind}{s}" for s in SPLITS[args.split]]
        else:
            parser.error(f"unknown kind {kind!r}; expected {', '.join([*GENERATORS, 'real'])}")
    seeds = parse_seeds(args.pfseg_seeds)
    if len(seeds) < 2:
        parser.error(f"--pfseg-seeds needs at least two seeds to measure a noise; got {args.pfseg_seeds!r}")
    rows = measured(cases, seeds, args.runs / pfseg_hash())
    kinds = ", ".join(dict.fromkeys(kind_of(c) for c in cases))
    header = (
        f"split {args.split}; {METHOD} with its defaults, kinds {kinds}; cells: mean over the sequences of each "
        "one's mean Dice (key frames left out) at each pfseg --seed; lost: Dice < 0.5 where truth >= 50 px; worst: "
        "the lowest sequence mean at each seed"
    )
    emit(markdown(rows, seeds, header), args.markdown)


if __name__ == "__main__":
    main()
