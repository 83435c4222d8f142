"""Robust benchmark: pfseg's defaults on many random sequences of every kind, and on real anatomy.

    python -m benchmarks.robust [--split dev|heldout] [--kinds a,b,...,real] [--seeds 0-4]
                                [--methods deform_pfmt,...] [--set KEY=VALUE] [--jobs 2]
                                [--markdown FILE] [--json FILE]

Every synthetic kind (``benchmarks/generators.py``: the parameter ranges;
``benchmarks/kinds.py``: the kinds) is a family of sequences, one per seed.
Seeds are split: ``dev`` (0-9, and any other seed below 1000 given with
``--seeds`` to look for rarer failures) may be looked at and tuned on;
``heldout`` (1000-1019, and every seed from 1000 up) is only ever reported.  ``real`` is the AAL structures on the
Colin27 T1 and the Colin27 ventricles (``benchmarks/anatomy.py``).

pfseg runs with its defaults (no config file) except for the method and
``--set``; the scikit-image scripts of ``benchmarks/baselines.py`` and
``keep_first_mask`` run on the same sequences from the same key frames.
Their per-frame Dice is cached in ``benchmarks/.cache/`` under a hash of the
generator and baseline code, so a rerun only tracks with pfseg.

Reported per kind and method: the mean over sequences of each sequence's
mean Dice (over every frame but the key frames), the 10th percentile and the
worst of those sequence means, and the share of lost frames (Dice < 0.5 where
the truth has at least ``LOST_MIN_PX`` pixels).  Then, per kind that has
any, the frames that do not show the object (the truth's contrast-to-noise
below ``VISIBLE_CNR``, :mod:`benchmarks.visibility`) and the frames whose
truth is empty: the lost share over the frames that show the object, and
how many empty truths were estimated empty.  For pfseg methods also the
suspect flags against truth: recall (the share of frames with Dice <
``POOR_DICE`` that are flagged) and precision (the share of flagged frames
that are below it), and the time per frame.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from .anatomy import real_case_names
from .baselines import BASELINES
from .cases import cached_baselines, load_case, per_frame
from .kinds import GENERATORS
from .markdown import emit
from .visibility import VISIBLE_CNR, sequence_cnr

SPLITS = {"dev": list(range(0, 10)), "heldout": list(range(1000, 1020))}
LOST_MIN_PX = 50
POOR_DICE = 0.8
DEFAULT_METHODS = ["deform_pfmt", *BASELINES]
# per-frame numbers of pfseg's report kept in the JSON rows, to study the suspect flags against truth
FEATURES = (
    "confidence",
    "ess",
    "modes",
    "region_per_length",
    "fit",
    "area_change",
    "area_from_key",
    "suspect_reasons",
    "evidence_weight",
    "hidden_share",
    "shape_from_key",
)


def run_pfseg(method, frames, keys, seed, overrides=()):
    """Per-frame masks, suspect flags and seconds per tracked frame of pfseg with its defaults."""
    from pfseg.config import load_config
    from pfseg.tracking import TRACKERS, track_frames
    from pfseg.tracking.quality import assess

    config = load_config(overrides=[f"tracker.method={method}", *overrides])
    tracker = TRACKERS[method](config, np.random.default_rng(seed))
    t0 = time.perf_counter()
    try:
        result = track_frames(tracker, frames, keys, bridged=config.tracker.bridging == "both_ends")
    finally:
        tracker.close()
    seconds = (time.perf_counter() - t0) / max(len(frames) - len(keys), 1)
    assess(result.frames, tracker.n)
    suspect = np.array([bool(r.extra.get("suspect")) for r in result.frames])
    features = [{k: r.extra.get(k) for k in FEATURES} for r in result.frames]
    for f, r in zip(features, result.frames):
        f["area"] = r.area
        p = r.probability.astype(np.int32) if r.probability is not None else None
        f["uncertain_px"] = int(((p > 25) & (p < 230)).sum()) if p is not None else 0
    return result.masks, suspect, seconds, features


def case_row(case, kind, method, d, truth, keys, seconds, suspect=None, cnr=None):
    """One (case, method)'s row: per-frame Dice ``d`` (T,) against ``truth`` (T, M, N) and what is counted of it.

    ``cnr`` (T,), the truth's contrast-to-noise per frame (:func:`benchmarks.visibility.sequence_cnr`), adds
    the lost frames counted over the frames that show the object only; without it every counted frame shows it.
    Frames whose truth is empty count apart: ``empty_hit`` of the ``empty`` ones were estimated empty.
    """
    tracked = np.ones(len(d), bool)
    tracked[list(keys)] = False
    area = truth.sum(axis=(1, 2))
    counted = tracked & (area >= LOST_MIN_PX)
    visible = counted if cnr is None else counted & (np.nan_to_num(np.asarray(cnr), nan=0.0) >= VISIBLE_CNR)
    empty = tracked & (area == 0)
    row = {
        "case": case,
        "kind": kind,
        "method": method,
        "mean": float(d[tracked].mean()),
        "min": float(d[tracked].min()),
        "lost": int((d[counted] < 0.5).sum()),
        "counted": int(counted.sum()),
        "lost_visible": int((d[visible] < 0.5).sum()),
        "counted_visible": int(visible.sum()),
        "empty": int(empty.sum()),
        "empty_hit": int((d[empty] == 1.0).sum()),  # Dice is 1 on an empty truth only if the estimate is empty
        "frames": int(tracked.sum()),
        "keys": sorted(int(k) for k in keys),
        "s_per_frame": seconds,
        "dice": [round(float(x), 4) for x in d],
    }
    if suspect is not None:
        row["suspect"] = [bool(x) for x in suspect]
    return row


def kind_of(case):
    return "real" if case in real_case_names() else case[0]


def evaluate(cases, methods, seed=0, overrides=(), jobs=2):
    baselines = [m for m in methods if m in BASELINES]
    cached = cached_baselines(cases, baselines, jobs) if baselines else {}
    rows = []
    for case in cases:
        frames, truth, keys = load_case(case)
        cnr = sequence_cnr(frames, truth)
        for method in methods:
            if method in BASELINES:
                d, seconds = cached[(case, method)]
                rows.append(case_row(case, kind_of(case), method, d, truth, keys, seconds, cnr=cnr))
            else:
                masks, suspect, seconds, features = run_pfseg(method, frames, keys, seed, overrides)
                d = per_frame(masks, truth)
                rows.append(case_row(case, kind_of(case), method, d, truth, keys, seconds, suspect, cnr))
                rows[-1]["features"] = features
            r = rows[-1]
            print(
                f"{case:28s} {method:20s} mean {r['mean']:.3f}  min {r['min']:.3f}  lost {r['lost']:3d}/"
                f"{r['counted']:3d}  {1000 * r['s_per_frame']:7.1f} ms/frame  {frames.shape[1:]}",
                flush=True,
            )
    return rows


def summarise(rows, group):
    """Per (group, method): mean, 10th percentile and worst of the case means, lost share, suspect quality."""
    out = {}
    for key in dict.fromkeys((group(r), r["method"]) for r in rows):
        rs = [r for r in rows if (group(r), r["method"]) == key]
        means = np.array([r["mean"] for r in rs])
        s = {
            "n": len(rs),
            "mean": float(means.mean()),
            "p10": float(np.percentile(means, 10)),
            "worst": float(means.min()),
            "lost": sum(r["lost"] for r in rs) / max(sum(r["counted"] for r in rs), 1),
            "lost_visible": sum(r.get("lost_visible", r["lost"]) for r in rs)
            / max(sum(r.get("counted_visible", r["counted"]) for r in rs), 1),
            "left_out": sum(r["counted"] - r.get("counted_visible", r["counted"]) for r in rs),
            "counted": sum(r["counted"] for r in rs),
            "empty": sum(r.get("empty", 0) for r in rs),
            "empty_hit": sum(r.get("empty_hit", 0) for r in rs),
            "s_per_frame": float(np.mean([r["s_per_frame"] for r in rs])),
        }
        if "suspect" in rs[0]:
            s.update(suspect_quality(rs))
        out[key] = s
    return out


def suspect_quality(rows):
    """Recall and precision of the suspect flags for frames below POOR_DICE (key frames left out)."""
    poor, flagged, both = 0, 0, 0
    for r in rows:
        tracked = np.array([i not in r.get("keys", ()) for i in range(len(r["dice"]))])
        d, f = np.array(r["dice"])[tracked], np.array(r["suspect"])[tracked]
        poor += int((d < POOR_DICE).sum())
        flagged += int(f.sum())
        both += int(((d < POOR_DICE) & f).sum())
    return {
        "poor_frames": poor,
        "flagged": flagged,
        "recall": both / poor if poor else float("nan"),
        "precision": both / flagged if flagged else float("nan"),
    }


def markdown(rows, methods):
    lines = ["| kind | n | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    by_kind = summarise(rows, lambda r: r["kind"])
    real = [r for r in rows if r["kind"] == "real"]
    by_case = summarise(real, lambda r: r["case"]) if real else {}
    for kind in dict.fromkeys(r["kind"] for r in rows):
        cells = [
            f"{by_kind[(kind, m)]['mean']:.3f} / {by_kind[(kind, m)]['p10']:.2f} / "
            f"{100 * by_kind[(kind, m)]['lost']:.1f} %"
            for m in methods
        ]
        lines.append(f"| {kind} | {by_kind[(kind, methods[0])]['n']} | " + " | ".join(cells) + " |")
    for case in dict.fromkeys(r["case"] for r in real):
        cells = [f"{by_case[(case, m)]['mean']:.3f} / {100 * by_case[(case, m)]['lost']:.0f} %" for m in methods]
        lines.append(f"| real: {case} | 1 | " + " | ".join(cells) + " |")
    lines += visibility_table(by_kind, methods)
    suspects = [m for m in methods if m not in BASELINES]
    if suspects:
        lines += [
            "",
            f"| suspect flags (Dice < {POOR_DICE:.1f}) | poor frames | flagged | recall | precision |",
            "|---|---|---|---|---|",
        ]
        for m in suspects:
            q = suspect_quality([r for r in rows if r["method"] == m])
            lines.append(f"| {m} | {q['poor_frames']} | {q['flagged']} | {q['recall']:.2f} | {q['precision']:.2f} |")
        lines += [
            "",
            "| time | " + " | ".join(methods) + " |",
            "|---|" + "---|" * len(methods),
            "| ms per frame | "
            + " | ".join(f"{1000 * np.mean([r['s_per_frame'] for r in rows if r['method'] == m]):.0f}" for m in methods)
            + " |",
        ]
    return "\n".join(lines)


def visibility_table(by_kind, methods):
    """The lines of the table of the frames that do not show the object or have none, per kind that has any."""
    kinds = [k for k in dict.fromkeys(k for k, _ in by_kind) if by_kind[(k, methods[0])]["left_out"] or
             by_kind[(k, methods[0])]["empty"]]  # fmt: skip
    if not kinds:
        return []
    lines = [
        "",
        f"| kind | frames counted / not showing the object (CNR < {VISIBLE_CNR:.0f}) / truth empty | "
        + " | ".join(methods) + " |",
        "|---|---|" + "---|" * len(methods),
    ]  # fmt: skip
    for kind in kinds:
        first = by_kind[(kind, methods[0])]
        cells = []
        for m in methods:
            s = by_kind[(kind, m)]
            empty = f"{s['empty_hit']} / {s['empty']} empty" if s["empty"] else "-"
            cells.append(f"{100 * s['lost_visible']:.1f} % lost where seen; {empty}")
        lines.append(
            f"| {kind} | {first['counted']} / {first['left_out']} / {first['empty']} | " + " | ".join(cells) + " |"
        )
    return lines


def parse_seeds(text):
    seeds = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        seeds.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    return seeds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", choices=sorted(SPLITS), default="dev")
    parser.add_argument("--kinds", default=",".join([*GENERATORS, "real"]))
    parser.add_argument("--seeds", default=None, help="seeds instead of the split's, e.g. 0-4 or 1000,1003")
    parser.add_argument("--real", default=None, help="real cases instead of all, comma-separated")
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    parser.add_argument("--seed", type=int, default=0, help="pfseg's --seed")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--jobs", type=int, default=2, help="processes for the baselines")
    parser.add_argument("--markdown", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds) if args.seeds else SPLITS[args.split]
    cases = []
    for kind in args.kinds.split(","):
        if kind == "real":
            cases += args.real.split(",") if args.real else real_case_names()
        elif kind in GENERATORS:
            cases += [f"{kind}{s}" for s in seeds]
        else:
            parser.error(f"unknown kind {kind!r}; expected {', '.join([*GENERATORS, 'real'])}")
    methods = args.methods.split(",")
    rows = evaluate(cases, methods, args.seed, args.overrides, args.jobs)
    table = markdown(rows, methods)
    settings = f"; pfseg with {', '.join(args.overrides)}" if args.overrides else ""
    header = (
        f"split {args.split if not args.seeds else 'seeds ' + args.seeds}{settings}; cells: mean Dice of the "
        f"sequences / 10th percentile / lost frames (Dice < 0.5 where truth >= {LOST_MIN_PX} px); real: mean / lost"
    )
    emit(header + "\n\n" + table, args.markdown)
    if args.json:
        args.json.write_text(
            json.dumps({"split": args.split, "seeds": seeds, "overrides": args.overrides, "rows": rows}, indent=1)
        )


if __name__ == "__main__":
    main()
