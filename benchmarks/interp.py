"""Outlines on every k-th slice, the rest filled: pfseg against the interpolation a user already has.

    python -m benchmarks.interp [--k 3,5,10,20] [--real CASE,...] [--methods pfseg,copy_nearest,...]
                                [--seed 0] [--set KEY=VALUE] [--markdown FILE] [--json FILE]

A user outlines every k-th slice of a structure in ITK-SNAP or 3D Slicer
(the structure's first and last slice are always outlined) and saves them as
a label volume; pfseg gets those slices as its key frames, with its defaults,
and fills the others.  The same keys go to the anchors of
``benchmarks/anchors.py`` (copy the nearest key, signed-distance
interpolation plain and centroid-aligned, ITK's morphological contour
interpolation) in the same run.  Every real case of ``benchmarks/anatomy.py``:
the AAL structures of the Colin27 T1 sliced axially and coronally, the
Colin27 ventricles, and the cases of the second brain (the MNI ICBM152
template).  None of these cases has a held-out split: they were looked at
while developing, which the docs say.

Reported per k: the mean over structures of each structure's mean Dice on
its non-key slices, the worst structure, and each method's time per filled
slice; per structure, every method's mean.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from pfseg.metrics import dice

from .anatomy import held_out_case_names, other_brain_case_names, real_case, real_case_names, sagittal_case_names
from .anchors import ANCHORS, available_anchors, keys_every
from .markdown import emit

DEFAULT_K = (3, 5, 10, 20)
# per-frame numbers of pfseg's report kept in the JSON rows, to study the suspect flags against truth
FEATURES = ("suspect_reasons", "confidence", "tracks_agree", "shape_vs_tracks", "keys_agree", "image_trust", "bridge")
POOR_DICE = 0.8  # the suspect flags are scored against the slices below this, as in the robust benchmark
MARGIN = 0.02  # the bar: pfseg's mean at least the best anchor's + this, no structure below its best - this


def fill_pfseg(frames, keys: dict, seed: int = 0, overrides=()):
    """pfseg's defaults given the key slices, as ``pfseg track`` makes them: (masks (T, M, N), suspect (T,), calibration)."""
    from pfseg.config import load_config
    from pfseg.tracking import TRACKERS, assess, track_frames

    config = load_config(overrides=list(overrides))
    tracker = TRACKERS[config.tracker.method](config, np.random.default_rng(seed))
    try:
        result = track_frames(tracker, frames, keys, bridged=config.tracker.bridging == "both_ends")
    finally:
        tracker.close()
    assess(result.frames, tracker.n)
    suspect = np.array([bool(r.extra.get("suspect")) for r in result.frames])
    features = [{k: r.extra.get(k) for k in FEATURES} | {"area": r.area} for r in result.frames]
    return result.masks, suspect, result.frames[min(keys)].extra.get("calibration"), features


def shape_alone(keys: dict, n: int) -> np.ndarray:
    """The shape the keys imply on every slice between them (:mod:`pfseg.levelset.interpolation`), keys as drawn."""
    from pfseg.levelset.interpolation import interpolated_sdfs

    order = sorted(keys)
    shapes = interpolated_sdfs(keys, [t for t in range(order[0] + 1, order[-1]) if t not in keys])
    return np.stack([keys[t] if t in keys else shapes[t] < 0 for t in range(n)])


PFSEG_METHODS = ("pfseg", "pfseg_shape", "pfseg_forward")


def evaluate(cases, ks, methods, seed=0, overrides=()) -> list:
    rows = []
    for case in cases:
        c = real_case(case)
        n = len(c.truth)
        for k in ks:
            order = keys_every(n, k)
            keys = {t: c.truth[t] for t in order}
            between = [t for t in range(n) if t not in keys]
            if not between:
                continue
            for method in methods:
                t0 = time.perf_counter()
                extra = {}
                if method == "pfseg_forward":  # pfseg before bridges: each gap tracked from its lower key
                    masks = fill_pfseg(c.frames, keys, seed, [*overrides, "tracker.bridging=forward"])[0]
                elif method == "pfseg_shape":  # the shape pfseg's bridges are held to, without the image
                    masks = shape_alone(keys, n)
                elif method == "pfseg":
                    masks, suspect, calibration, features = fill_pfseg(c.frames, keys, seed, overrides)
                    extra = {"suspect": [bool(suspect[t]) for t in between], "calibration": calibration}
                    extra["features"] = [features[t] for t in between]
                else:
                    masks = ANCHORS[method](keys, n)
                seconds = (time.perf_counter() - t0) / len(between)
                d = np.array([dice(masks[t], c.truth[t]) for t in between])
                rows.append(
                    {
                        "case": case,
                        "k": k,
                        "method": method,
                        "mean": float(d.mean()),
                        "min": float(d.min()),
                        "slices": n,
                        "keys": order,
                        "s_per_slice": seconds,
                        "dice": [round(float(x), 4) for x in d],
                        **extra,
                    }
                )
                print(f"{case:28s} k={k:<3d} {method:14s} mean {d.mean():.3f}  min {d.min():.3f}", flush=True)
    return rows


def case_set(case: str) -> str:
    """ "held-out" for the cases no benchmark was developed on (:func:`held_out_case_names`), else "development"."""
    return "held-out" if case in held_out_case_names() else "development"


def markdown(rows, methods) -> str:
    ks = sorted({r["k"] for r in rows})
    cases = list(dict.fromkeys(r["case"] for r in rows))
    lines = []
    for name in ("development", "held-out"):
        chosen = [r for r in rows if case_set(r["case"]) == name]
        if chosen:
            lines += [f"**{name.capitalize()} cases** ({len({r['case'] for r in chosen})}):", ""]
            lines += [*_summary(chosen, methods, ks), ""]
    lines += ["Per structure, mean Dice on the non-key slices at each k:", ""]
    lines += ["| structure | k | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for case in cases:
        for k in ks:
            vals = {r["method"]: r["mean"] for r in rows if r["case"] == case and r["k"] == k}
            if vals:
                best = max(vals.values())
                cells = [f"**{vals[m]:.3f}**" if vals[m] == best else f"{vals[m]:.3f}" for m in methods]
                lines.append(f"| {case} | {k} | " + " | ".join(cells) + " |")
    if "pfseg" in methods:
        lines += [
            "",
            "The evidence gain and the image trust each run measured on its own outlines, and the suspect flags "
            f"on the filled slices (a slice counts as poor below Dice {POOR_DICE}):",
        ]
        for name in ("development", "held-out"):
            chosen = [r for r in rows if r["method"] == "pfseg" and case_set(r["case"]) == name]
            if chosen:
                lines += ["", f"{name.capitalize()} cases:", "", *_trust_and_flags(chosen, ks)]
    times = [f"{1000 * np.mean([r['s_per_slice'] for r in rows if r['method'] == m]):.1f}" for m in methods]
    lines += ["", "| ms per filled slice | " + " | ".join(times) + " |", "|---|" + "---|" * len(methods)]
    return "\n".join(lines)


def _summary(rows, methods, ks) -> list:
    """Per k: every method's mean over structures (worst in brackets), the best anchor, pfseg's margin over it."""
    anchors = [m for m in methods if m not in PFSEG_METHODS]
    lines = [
        "Mean over structures of the mean Dice on the non-key slices (worst structure in brackets); the last columns: "
        "the best anchor's mean, pfseg's margin over it and the structures where pfseg is more than "
        f"{MARGIN} below that structure's best anchor.",
        "",
        "| k | structures | " + " | ".join(methods) + " | best anchor | pfseg - best | below best - 0.02 |",
        "|---|---|" + "---|" * (len(methods) + 3),
    ]
    for k in ks:
        cells, per = [], {}
        for m in methods:
            means = {r["case"]: r["mean"] for r in rows if r["k"] == k and r["method"] == m}
            per[m] = means
            cells.append(f"{np.mean(list(means.values())):.3f} ({min(means.values()):.2f})")
        n = len(per[methods[0]])
        extra = ["", "", ""]
        if anchors:
            best = max(anchors, key=lambda m: np.mean(list(per[m].values())))
            extra = [f"{best} {np.mean(list(per[best].values())):.3f}", "", ""]
            if "pfseg" in per:
                margin = np.mean(list(per["pfseg"].values())) - np.mean(list(per[best].values()))
                below = [c for c in per["pfseg"] if per["pfseg"][c] < max(per[a][c] for a in anchors) - MARGIN]
                extra[1:] = [f"{margin:+.3f}", f"{len(below)} of {n}: {', '.join(below)}" if below else f"0 of {n}"]
        lines.append(f"| {k} | {n} | " + " | ".join(cells) + " | " + " | ".join(extra) + " |")
    return lines


def _trust_and_flags(rows, ks) -> list:
    """Per k: the image trust pfseg measured (mean, and on how many structures above 0) and its suspect flags."""
    lines = [
        f"| k | evidence gain: median | above 0 | image trust: mean | above 0 | slices below Dice {POOR_DICE} | "
        "flagged | recall | precision |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k in ks:
        rs = [r for r in rows if r["k"] == k]
        trust = [r["calibration"]["image_trust"] if r.get("calibration") else 0.0 for r in rs]
        gain = [r["calibration"].get("intensity_gain", 0.0) if r.get("calibration") else 0.0 for r in rs]
        d = np.concatenate([r["dice"] for r in rs])
        f = np.concatenate([r["suspect"] for r in rs]).astype(bool)
        poor, both = d < POOR_DICE, (d < POOR_DICE) & f
        recall = both.sum() / poor.sum() if poor.any() else float("nan")
        precision = both.sum() / f.sum() if f.any() else float("nan")
        lines.append(
            f"| {k} | {np.median(gain):.2f} | {sum(g > 0 for g in gain)} of {len(rs)} | "
            f"{np.mean(trust):.2f} | {sum(t > 0 for t in trust)} of {len(rs)} | {int(poor.sum())} | "
            f"{int(f.sum())} | {recall:.2f} | {precision:.2f} |"
        )
    return lines


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k", default=",".join(map(str, DEFAULT_K)))
    p.add_argument("--real", default=None, help="cases instead of all, comma-separated")
    p.add_argument(
        "--methods",
        default=None,
        help="default: pfseg, its shape alone, its forward-only track, every anchor installed",
    )
    p.add_argument("--seed", type=int, default=0, help="pfseg's --seed")
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--markdown", type=Path)
    p.add_argument("--json", type=Path)
    p.add_argument("--from-json", type=Path, help="write the tables of an earlier run's --json instead of running")
    args = p.parse_args(argv)
    cases = (
        args.real.split(",")
        if args.real
        else real_case_names() + other_brain_case_names() + sagittal_case_names() + held_out_case_names()
    )
    methods = args.methods.split(",") if args.methods else [*PFSEG_METHODS, *available_anchors()]
    unknown = [m for m in methods if m not in PFSEG_METHODS and m not in ANCHORS]
    if unknown:
        p.error(f"unknown method {unknown[0]!r}; expected one of {', '.join([*PFSEG_METHODS, *ANCHORS])}")
    ks = [int(x) for x in args.k.split(",")]
    if args.from_json:
        doc = json.loads(args.from_json.read_text(encoding="utf-8"))
        rows, args.overrides = doc["rows"], doc["overrides"]
        methods = list(dict.fromkeys(r["method"] for r in rows))
    else:
        rows = evaluate(cases, ks, methods, args.seed, args.overrides)
    header = f"`python -m benchmarks.interp --k {args.k}`, pfseg's defaults, seed {args.seed}" + (
        f", {' '.join('--set ' + o for o in args.overrides)}" if args.overrides else ""
    )
    emit(header + "\n\n" + markdown(rows, methods), args.markdown)
    if args.json:
        args.json.write_text(json.dumps({"overrides": args.overrides, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
