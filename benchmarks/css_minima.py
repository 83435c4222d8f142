"""Minima-finding experiment: covariance scaled sampling against spherical sampling of equal volume.

    python -m benchmarks.css_minima [--samples 64] [--seeds 0-2] [--markdown F]

What Table 1 of the second source measures, on contours: on frames with
several plausible contours (a look-alike touching the object, case (e)
frame 10; a bar occluding it, case (d) frame 8; one frame per seed), start
from the true contour (the mode), estimate the Hessian of the cost with
respect to the deformation basis (translation + K normal displacements) by
finite differences, and draw the same number of samples from
N(mode, s^2 H^-1) (css) and from isotropic noise of the same volume (the
same determinant).  Every sample is optimised once (equal numbers of
samples and of local optimisations) by the level-set descent css uses in
the tracker, run to convergence (the region settles: fewer than 0.2 % of
its pixels change side over 5 steps; at most ``MAX_STEPS``), so that
"distinct" counts distinct minima.

Per frame kind, scale (1, 4, 8, 16) and sampling, summed over the seeds:
distinct minima found (optimised masks within Dice 0.97 of each other count
once), how many of them are low (cost within ``LOW_NATS`` of the lowest
minimum either sampling found on that frame), their median cost (the
distinct minima's), the median cost of the samples before optimisation,
and the share of optimisations stopped by ``MAX_STEPS`` before settling.
The cost is the tracker's region energy over a fixed window plus length,
over sigma_obs^2 (nats).  ``make bench-css`` runs it and writes
benchmarks/css.md.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from pfseg.config import load_config
from pfseg.levelset import energy, reinitialise, sdf_from_mask
from pfseg.smc.css import covariance_from_hessian, equal_volume_spherical_std, hessian
from pfseg.tracking.bases import DeformBasis
from pfseg.tracking.modes import mode_groups
from pfseg.tracking.particle_work import converged_evolution, mode_tracking_settings
from pfseg.tracking.single import fixed_flow
from pfseg.tracking.tracker import flow_from_config

from .challenges import make
from .markdown import emit

CASES = (
    ("e_lookalike_neighbour", 10, "(e) look-alike touching, frame 10"),
    ("d_occluding_bar", 8, "(d) occluding bar, frame 8"),
)
SCALES = (1, 4, 8, 16)
DICE_SAME = 0.97
MAX_STEPS = 400
LOW_NATS = 5.0  # a minimum within this many nats of the frame's lowest counts as low


class FrameCost:
    """The tracker's cost of contours on one frame, as a function of the basis state at the mode."""

    def __init__(self, frames, truth, t, config):
        self.config = config
        self.reach = max(config.levelset.band_width, config.energy.stats_band + 1.0)
        self.flow = fixed_flow(
            flow_from_config(config, fixed_means=(0.0, 1.0)), frames[0], truth[0], config.energy.stats_band
        )
        self.frame = np.ascontiguousarray(frames[t], dtype=np.float64)
        self.mode = reinitialise(sdf_from_mask(truth[t]), self.reach)
        self.basis = DeformBasis(config.tracker.K, config.tracker.interpolation)
        key = energy(frames[0], reinitialise(sdf_from_mask(truth[0]), self.reach), self.flow)
        self.scale = config.tracker.obs_scale * max(key["length"], 1.0)
        self.window = (0, self.frame.shape[0], 0, self.frame.shape[1])
        radius = np.sqrt(truth[0].sum() / np.pi)
        tc = config.tracker
        self.steps = self.basis.noise_std(tc.translation_noise, tc.deform_noise * radius, tc.affine_noise)
        # css's descent without the shape memory: the image's own minima
        self.mt = replace(
            mode_tracking_settings(config, True), iterations=MAX_STEPS, to_convergence=True, shape_weight=0.0
        )

    def level_set(self, v):
        return self.basis.apply(self.mode, v, self.reach)

    def of_phi(self, phi):
        return energy(self.frame, phi, self.flow, window=self.window)["total"] / self.scale

    def __call__(self, V):
        return np.array([self.of_phi(self.level_set(v)) for v in np.atleast_2d(V)])

    def optimised(self, phi):
        """(the minimum's level set, steps run)."""
        return converged_evolution(self.mt, phi, phi, self.frame, self.flow, None, None, 0.0)


def distinct(masks, costs):
    """Indices of the distinct minima, cheapest first: masks within Dice DICE_SAME are one, the cheapest kept."""
    groups = mode_groups(np.array(masks), -np.asarray(costs, dtype=float), DICE_SAME)
    return sorted((rep for rep, _ in groups), key=lambda i: costs[i])


def run_frame(name, t, n_samples, seed):
    """Per scale and sampling: the costs of the distinct minima, of the samples, and the unsettled count."""
    frames, truth = make(name, seed)
    cost = FrameCost(frames, truth, t, load_config())
    d = cost.basis.dim
    H = hessian(cost, np.zeros(d), cost.steps)
    cov = covariance_from_hessian(H, floor=1.0 / (25.0 * np.max(cost.steps) ** 2))  # at most 5x the noise std
    L = np.linalg.cholesky(cov)
    out = {}
    for s in SCALES:
        rng = np.random.default_rng(1000 * seed + s)
        z = rng.normal(size=(n_samples, d))
        sphere = equal_volume_spherical_std(cov, s)
        for label, samples in (("css", s * z @ L.T), ("spherical", sphere * z)):
            phis = [cost.level_set(v) for v in samples]
            raw = [cost.of_phi(p) for p in phis]
            runs = [cost.optimised(p) for p in phis]
            costs = np.array([cost.of_phi(p) for p, _ in runs])
            reps = distinct([p < 0 for p, _ in runs], costs)
            unsettled = sum(n >= MAX_STEPS for _, n in runs)
            out[(s, label)] = (costs[reps], np.array(raw), unsettled)
    return out


def summarise(per_frame, n_samples):
    """Rows per scale and sampling, over the frames (seeds) of one case."""
    lowest = [min(float(np.min(c)) for c, _, _ in frame.values()) for frame in per_frame]
    rows = []
    for key in per_frame[0]:
        minima = [frame[key][0] for frame in per_frame]
        rows.append(
            {
                "scale": key[0],
                "sampling": key[1],
                "minima": int(sum(len(m) for m in minima)),
                "low": int(sum(int(np.sum(m <= lo + LOW_NATS)) for m, lo in zip(minima, lowest))),
                "median_minimum": float(np.median(np.concatenate(minima))),
                "median_sample": float(np.median(np.concatenate([frame[key][1] for frame in per_frame]))),
                "unsettled": sum(frame[key][2] for frame in per_frame) / (n_samples * len(per_frame)),
            }
        )
    return rows


def parse_seeds(text):
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--seeds", default="0-2")
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    lines = [
        "| frame | scale | sampling | distinct minima | low minima | median cost of minima "
        "| median cost of samples | unsettled |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, t, label in CASES:
        for r in summarise([run_frame(name, t, args.samples, seed) for seed in seeds], args.samples):
            lines.append(
                f"| {label} | {r['scale']} | {r['sampling']} | {r['minima']} | {r['low']} | "
                f"{r['median_minimum']:.2f} | {r['median_sample']:.2f} | {100 * r['unsettled']:.0f} % |"
            )
            print(lines[-1], flush=True)
    text = "\n".join(
        [
            f"{args.samples} samples per frame and row, frames of seeds {args.seeds} summed; every sample optimised "
            f"once, to convergence (at most {MAX_STEPS} steps); costs are the tracker's (energy / sigma_obs^2, "
            f"nats); low: within {LOW_NATS:g} nats of the frame's lowest minimum.",
            "",
            *lines,
        ]
    )
    print()
    emit(text, args.markdown)


if __name__ == "__main__":
    main()
