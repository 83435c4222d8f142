"""PF-MT over the illumination against the full-dimension PF and the PF that ignores it, on kind (j).

    python -m benchmarks.illumination [--split dev|heldout] [--seeds 0-9] [--particles 64]
                                      [--markdown FILE] [--json FILE] [--plot FILE] [--reversal-stats]

The comparison of Kale et al. (PF-MT with a 3-D motion and 7-D
illumination state beats a full 10-D PF and a PF without illumination),
on pfseg's own illumination kind (j): shade to light, flicker, a sweeping
light spot, a contrast that reverses (``benchmarks/kinds.py``).  Methods,
all ``deform_pfmt`` with defaults otherwise:

- ``none``: region means fixed at the key frame (no illumination state);
- ``pf-mt``: ``energy.illumination: field``, ``illumination_fit: particle``:
  every particle's fields mode-tracked (refitted given its contour);
- ``frame``: the fields fitted once per frame for the whole cloud;
- ``full-pf``: ``illumination_fit: sampled``: the fields sampled with the
  rest of the state (the full-dimension PF).

First at equal particle counts (``--particles``), then at equal time:
``none`` and ``full-pf`` rerun with as many particles as PF-MT's time per
frame buys them (their measured time ratio on the same sequences, this
run, taken as linear in the particle count).  Reported per method: mean over sequences of the mean Dice, its
10th percentile and worst, the share of lost frames (Dice < 0.5), the mean
centroid error (pixels, frames where both regions exist), and ms per frame;
the plot shows the mean per-frame error (1 - Dice) along the sequences'
normalised time, per variant.  ``--reversal-stats`` instead tells, per
sequence whose contrast reverses, for how many frames the contrast stays
below the pixel noise and how often the path turns then.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .cases import load_case, per_frame
from .kinds import make_sequence
from .markdown import emit
from .robust import LOST_MIN_PX, SPLITS, parse_seeds, run_pfseg
from .visibility import sequence_cnr

FIELD = ["energy.illumination=field"]
METHODS = {
    "none": ["energy.illumination=none"],
    "pf-mt": [*FIELD, "energy.illumination_fit=particle"],
    "frame": [*FIELD, "energy.illumination_fit=frame"],
    "full-pf": [*FIELD, "energy.illumination_fit=sampled"],
}
REFERENCE = "pf-mt"  # the others get its time per frame in the equal-time runs
PLOT_BINS = 20  # the normalised time axis of the plot


def centroid_errors(masks, truth):
    """(T,) distance (pixels) between the centroids of mask and truth; nan where either is empty."""
    out = np.full(len(truth), np.nan)
    for t, (m, g) in enumerate(zip(masks, truth)):
        if m.any() and g.any():
            out[t] = float(np.hypot(*(np.argwhere(m).mean(0) - np.argwhere(g).mean(0))))
    return out


def run(cases, label, overrides, particles, seed=0):
    """One row per case of one method at one particle count."""
    rows = []
    for case in cases:
        frames, truth, keys = load_case(case)
        variant = make_sequence(case[0], int(case[1:])).params["variant"]
        masks, _, seconds, _ = run_pfseg(
            "deform_pfmt", frames, keys, seed, [*overrides, f"tracker.n_particles={particles}"]
        )
        d = per_frame(masks, truth)[1:]
        counted = truth[1:].sum(axis=(1, 2)) >= LOST_MIN_PX  # as the robust benchmark counts lost frames
        err = centroid_errors(masks, truth)[1:]
        rows.append(
            {
                "case": case, "variant": variant, "method": label, "particles": particles,
                "mean": float(d.mean()), "lost": int((d[counted] < 0.5).sum()), "frames": int(counted.sum()),
                "centroid_px": float(np.nanmean(err)) if np.isfinite(err).any() else float("nan"),
                "s_per_frame": seconds, "dice": [round(float(x), 4) for x in d],
            }
        )  # fmt: skip
        r = rows[-1]
        print(f"{case:8s} {r['variant']:9s} {label:8s} N={particles:3d} mean {r['mean']:.3f} lost {r['lost']:3d}/"
              f"{r['frames']:3d} {1000 * seconds:6.1f} ms/frame", flush=True)  # fmt: skip
    return rows


def summary(rows):
    means = np.array([r["mean"] for r in rows])
    return {
        "mean": float(means.mean()),
        "p10": float(np.percentile(means, 10)),
        "worst": float(means.min()),
        "lost": sum(r["lost"] for r in rows) / max(sum(r["frames"] for r in rows), 1),
        "centroid_px": float(np.nanmean([r["centroid_px"] for r in rows])),
        "ms": 1000 * float(np.mean([r["s_per_frame"] for r in rows])),
        "particles": rows[0]["particles"],
    }


def table(groups, title):
    lines = [f"#### {title}", "", "| method | particles | mean Dice | p10 | worst | lost | centroid error (px) | ms per frame |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, rows in groups.items():
        s = summary(rows)
        lines.append(
            f"| {label} | {s['particles']} | {s['mean']:.3f} | {s['p10']:.2f} | {s['worst']:.2f} | "
            f"{100 * s['lost']:.1f} % | {s['centroid_px']:.1f} | {s['ms']:.0f} |"
        )
    return lines


def by_variant(groups):
    variants = sorted({r["variant"] for rows in groups.values() for r in rows})
    lines = ["| method | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
    for label, rows in groups.items():
        cells = []
        for v in variants:
            rs = [r for r in rows if r["variant"] == v]
            cells.append(f"{np.mean([r['mean'] for r in rs]):.3f} (n={len(rs)})" if rs else "-")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def error_curve(rows):
    """(PLOT_BINS,) mean 1 - Dice over the sequences, along their normalised time."""
    curves = np.full((len(rows), PLOT_BINS), np.nan)
    for i, r in enumerate(rows):
        error = 1 - np.asarray(r["dice"], dtype=float)
        # each frame's bin along the sequence's normalised time
        bins = (np.arange(len(error)) * PLOT_BINS) // max(len(error), 1)
        for b in np.unique(bins):
            curves[i, b] = error[bins == b].mean()
    return np.nanmean(curves, axis=0)


def plot(groups, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = sorted({r["variant"] for rows in groups.values() for r in rows})
    fig, axes = plt.subplots(1, len(variants) + 1, figsize=(3.2 * (len(variants) + 1), 3.0), sharey=True)
    x = (np.arange(PLOT_BINS) + 0.5) / PLOT_BINS
    for ax, v in zip(axes, ["all", *variants]):
        for label, rows in groups.items():
            rs = rows if v == "all" else [r for r in rows if r["variant"] == v]
            if rs:
                ax.plot(x, error_curve(rs), label=label)
        ax.set_title(f"{v} (n={len(rs)})", fontsize=9)
        ax.set_xlabel("position in the sequence")
    axes[0].set_ylabel("mean per-frame error, 1 - Dice")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# a turn: the centroid's step changes direction by more than this
TURN_RADIANS = np.pi / 4
# the per-pixel contrast-to-noise ratios below which a reversal's frames are counted as unseen
UNSEEN_CNR = (1.0, 0.3)


def reversal_stats(cases):
    """Per reversal sequence: how long its contrast stays below the pixel noise, and how often the path turns
    within the span of those frames.

    A frame's contrast-to-noise ratio is the robust benchmark's (:func:`benchmarks.visibility.sequence_cnr`):
    |mean inside - mean of the ring just outside| over the frame's pixel noise, on the truth.
    """
    lines = ["| sequence | frames | CNR at the key | " + " | ".join(f"frames (turns) with CNR < {c}" for c in UNSEEN_CNR) + " |",
             "|---|---|---|" + "---|" * len(UNSEEN_CNR)]  # fmt: skip
    for case in cases:
        if make_sequence(case[0], int(case[1:])).params["variant"] != "reversal":
            continue
        frames, truth, _ = load_case(case)
        cnr = sequence_cnr(frames, truth)
        steps = np.diff([np.argwhere(m).mean(0) for m in truth], axis=0)
        cos = np.sum(steps[1:] * steps[:-1], axis=1) / np.maximum(
            np.linalg.norm(steps[1:], axis=1) * np.linalg.norm(steps[:-1], axis=1), 1e-12
        )
        turns = np.flatnonzero(cos < np.cos(TURN_RADIANS)) + 1
        cells = []
        for c in UNSEEN_CNR:
            low = np.flatnonzero(np.array(cnr) < c)
            inside = [int(t) for t in turns if len(low) and low.min() <= t <= low.max()]
            cells.append(f"{len(low)} ({len(inside)})")
        lines.append(f"| {case} | {len(frames)} | {cnr[0]:.1f} | " + " | ".join(cells) + " |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=sorted(SPLITS), default="heldout")
    ap.add_argument("--seeds", help="seeds instead of the split's, e.g. 0-4 or 1,3")
    ap.add_argument("--particles", type=int, default=64)
    ap.add_argument("--markdown", type=Path)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--reversal-stats", action="store_true", help="only the reversal sequences' unseen stretches")
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds) if a.seeds else SPLITS[a.split]
    cases = [f"j{s}" for s in seeds]
    if a.reversal_stats:
        emit("\n".join(reversal_stats(cases)), a.markdown)
        return
    from pfseg.config import load_config
    from pfseg.tracking import TRACKERS, warm_up

    warm_up(TRACKERS["deform_pfmt"], load_config())  # numba's cache loaded before the first timed case
    equal_n = {label: run(cases, label, o, a.particles) for label, o in METHODS.items()}
    budget = summary(equal_n[REFERENCE])["ms"]
    equal_t = {REFERENCE: equal_n[REFERENCE]}
    for label in ("none", "full-pf"):
        n = int(round(a.particles * budget / summary(equal_n[label])["ms"]))
        equal_t[label] = run(cases, label, METHODS[label], n) if n != a.particles else equal_n[label]
    seeds_text = a.seeds or a.split
    lines = [
        f"### Illumination, kind (j), seeds {seeds_text} ({len(cases)} sequences)",
        "",
        "`python -m benchmarks.illumination " + (f"--seeds {a.seeds}`" if a.seeds else f"--split {a.split}`"),
        "",
        *table(equal_n, f"Equal particle counts ({a.particles})"),
        "",
        *table(equal_t, f"Equal time (about {budget:.0f} ms per frame, PF-MT's at {a.particles} particles)"),
        "",
        "#### Mean Dice per variant, equal particle counts",
        "",
        *by_variant(equal_n),
    ]
    emit("\n".join(lines), a.markdown)
    if a.plot:
        plot(equal_n, a.plot)
    if a.json:
        a.json.write_text(json.dumps({"equal_particles": equal_n, "equal_time": equal_t}), encoding="utf-8")


if __name__ == "__main__":
    main()
