"""Real structures past their ends: does pfseg leave the slices beyond a structure empty?

    python -m benchmarks.ends [--margin 6] [--sets seen,absent] [--markdown FILE]

The robust benchmark's real cases hold only the slices a structure covers
(at least ``MIN_TRUTH_PX`` pixels), so none of them asks whether pfseg
knows where a structure ends.  Here the same AAL structures and axes keep
``--margin`` slices beyond each end (where the truth is empty), the key is
the largest slice as in the robust benchmark, and pfseg runs with its
defaults and each ``tracker.frame_modes`` set given.  Reported per set: the
mean Dice over the slices the structure covers (the key left out), the
share of the empty-truth slices pfseg left empty, and the mean area it
put on them.  The cases are built here from :mod:`benchmarks.anatomy`'s
volumes, so the robust benchmark's cases and its cache stay as they are.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from .anatomy import AXES, MIN_TRUTH_PX, SAMPLE, STRUCTURES, _truth_frames
from .markdown import emit
from .robust import run_pfseg

DEFAULT_MARGIN = 6


@dataclass
class EndsCase:
    """A structure's slices with ``margin`` slices beyond each end: frames, truth (T, M, N), the key slice."""

    name: str
    frames: np.ndarray
    truth: np.ndarray
    key: int


def ends_case(structure: str, axis: str, margin: int = DEFAULT_MARGIN) -> EndsCase:
    """The AAL ``structure`` sliced along ``axis`` from ``margin`` slices before it to ``margin`` after it."""
    from pfseg.io.readers import read_sequence

    frames = np.asarray(read_sequence(SAMPLE / "atlas" / f"{structure}.nii.gz", axis=axis).frames)
    truth = _truth_frames(SAMPLE / "atlas" / f"{structure}_truth.nii.gz", axis)
    covered = np.flatnonzero(truth.sum(axis=(1, 2)) >= MIN_TRUTH_PX)
    lo, hi = max(int(covered.min()) - margin, 0), min(int(covered.max()) + 1 + margin, len(truth))
    frames, truth = frames[lo:hi], truth[lo:hi]
    key = int(np.argmax(truth.sum(axis=(1, 2))))
    return EndsCase(f"{structure}_{AXES[axis]}", frames, truth, key)


def scored(case: EndsCase, masks) -> dict:
    """Dice over the covered slices (not the key), and the empty-truth slices left empty, of one run's masks."""
    areas = case.truth.sum(axis=(1, 2))
    covered = [t for t in np.flatnonzero(areas >= MIN_TRUTH_PX) if t != case.key]
    dice = [2 * (masks[t] & case.truth[t]).sum() / (masks[t].sum() + case.truth[t].sum()) for t in covered]
    empty = np.flatnonzero(areas == 0)
    left = [int(masks[t].sum()) for t in empty]
    return {
        "case": case.name,
        "dice": float(np.mean(dice)) if dice else float("nan"),
        "empty": len(empty),
        "left_empty": sum(a == 0 for a in left),
        "area_on_empty": float(np.mean(left)) if left else 0.0,
    }


def markdown(rows: dict, margin: int, sets) -> str:
    """Per mode set: mean Dice over the covered slices, empty-truth slices left empty, mean area put on them."""
    lines = [
        f"### Real structures past their ends ({margin} slices beyond each)",
        "",
        f"`python -m benchmarks.ends --margin {margin} --sets {','.join(sets)}`",
        "",
        "| tracker.frame_modes | structures | mean Dice (covered slices) | empty truths left empty | px put on them |",
        "|---|---|---|---|---|",
    ]
    for name in sets:
        rs = rows[name]
        empty, left = sum(r["empty"] for r in rs), sum(r["left_empty"] for r in rs)
        area = np.mean([r["area_on_empty"] for r in rs])
        dice = np.mean([r["dice"] for r in rs])
        lines.append(
            f"| {name} | {len(rs)} | {dice:.3f} | {left} / {empty} ({100 * left / max(empty, 1):.0f} %) | {area:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--margin", type=int, default=DEFAULT_MARGIN)
    parser.add_argument("--sets", default="seen,absent", help="tracker.frame_modes sets, comma-separated")
    parser.add_argument("--markdown", default=None)
    args = parser.parse_args(argv)
    sets = args.sets.split(",")
    cases = [ends_case(s, a, args.margin) for s in STRUCTURES for a in AXES]
    rows: dict = {name: [] for name in sets}
    for case in cases:
        for name in sets:
            masks = run_pfseg("deform_pfmt", case.frames, {case.key: case.truth[case.key]}, 0,
                              [f"tracker.frame_modes={name}"])[0]  # fmt: skip
            row = scored(case, np.asarray(masks))
            rows[name].append(row)
            print(f"{case.name:24s} {name:8s} dice {row['dice']:.3f} empty {row['left_empty']}/{row['empty']}"
                  f" px on empty {row['area_on_empty']:.0f}", flush=True)  # fmt: skip
    emit(markdown(rows, args.margin, sets), args.markdown)


if __name__ == "__main__":
    main()
