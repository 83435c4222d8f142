"""How much the image says at each case's key frame: the smoothed contrast-to-noise ratio (`make bench-evidence`).

    python -m benchmarks.evidence [--split dev|heldout] [--seeds 20] [--markdown FILE]

``energy.evidence: measured`` weighs the image energy by
``min(1, (CNR / 3)^2)`` with this CNR (:func:`pfseg.levelset.energy.evidence`:
``|c_in - c_out|`` of the smoothed key frame over its smoothed spread, in
the band of ``energy.stats_band`` pixels around the key region). Reported
per synthetic kind (the robust benchmark's sequences, the split's seeds)
and for the real cases (every key frame): min, median and max of the CNR,
and the evidence weight it gives. No tracking: the key frames alone.
"""

from __future__ import annotations

import numpy as np

from pfseg.config import load_config
from pfseg.levelset.energy import evidence, evidence_weight

from .anatomy import real_case_names
from .cases import load_case
from .markdown import emit, split_parser

SPLITS = {"dev": 0, "heldout": 1000}
KINDS = "abcdefghi"


def key_cnrs(case: str, band: float) -> list:
    """The CNR of every key frame of ``case``."""
    frames, _, keys = load_case(case)
    return [evidence(np.asarray(frames[t], np.float64), np.asarray(mask, bool), band) for t, mask in keys.items()]


def run(split: str, n_seeds: int) -> dict:
    band = load_config().energy.stats_band
    groups = {k: [c for s in range(n_seeds) for c in key_cnrs(f"{k}{SPLITS[split] + s}", band)] for k in KINDS}
    groups["real"] = [c for case in real_case_names() if case != "ventricles_axial" for c in key_cnrs(case, band)]
    groups["real: ventricles"] = key_cnrs("ventricles_axial", band)
    return groups


def markdown(groups: dict, split: str) -> str:
    lines = [
        f"split {split}; smoothed contrast-to-noise at the key frames (real: AAL grey nuclei of the Colin27 T1)",
        "",
        "| cases | key frames | CNR min | median | max | evidence weight, min | key frames weighed below 1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, values in groups.items():
        v = np.array(values)
        below = sum(evidence_weight(c) < 1 for c in v)
        lines.append(
            f"| {name} | {len(v)} | {v.min():.2f} | {np.median(v):.2f} | {v.max():.2f} "
            f"| {evidence_weight(v.min()):.3f} | {below} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = split_parser(__doc__, SPLITS)
    args = p.parse_args(argv)
    emit(markdown(run(args.split, args.seeds), args.split), args.markdown)


if __name__ == "__main__":
    main()
