"""Minima-finding experiment: covariance scaled sampling against spherical sampling of equal volume.

    python -m benchmarks.css_minima [--samples 64] [--markdown F]

In the spirit of the second source's table: on one frame with several
plausible contours (a look-alike touching the object, case (e) frame 10; a
bar occluding it, case (d) frame 8), start from the true contour (the mode),
estimate the Hessian of the cost with respect to the deformation basis
(translation + K normal displacements) by finite differences, and draw the
same number of samples from N(mode, s^2 H^-1) (css) and from isotropic
noise of the same volume (the same determinant).  Each sample's contour is
then optimised (the level-set steps of mode tracking, 40 of them) and the
table gives, for scales 1, 4 and 8, the number of distinct minima found
(optimised masks within Dice 0.97 of each other count once), the median
cost of the minima, and the median cost of the unoptimised samples.  The
cost is the tracker's: region energy over a fixed window plus length, over
sigma_obs^2.  ``make bench-css`` runs it and writes benchmarks/css.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pfseg.config import load_config
from pfseg.levelset import energy, evolve, reinitialise, sdf_from_mask
from pfseg.smc.css import covariance_from_hessian, equal_volume_spherical_std, hessian
from pfseg.tracking.base import flow_from_config
from pfseg.tracking.bases import DeformBasis
from pfseg.tracking.single import fixed_flow

from .challenges import make

CASES = (
    ("e_lookalike_neighbour", 10, "(e) look-alike touching, frame 10"),
    ("d_occluding_bar", 8, "(d) occluding bar, frame 8"),
)
SCALES = (1, 4, 8)
DICE_SAME = 0.97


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

    def level_set(self, v):
        return self.basis.apply(self.mode, v, self.reach)

    def of_phi(self, phi):
        return energy(self.frame, phi, self.flow, window=self.window)["total"] / self.scale

    def __call__(self, V):
        return np.array([self.of_phi(self.level_set(v)) for v in np.atleast_2d(V)])

    def optimised(self, phi):
        ls = self.config.levelset
        return evolve(
            phi,
            self.frame,
            self.flow,
            40,
            band_width=ls.band_width,
            dt=ls.dt,
            reinit_every=ls.reinit_every,
            reinit_start=False,
        )


def distinct(masks):
    reps = []
    for m in masks:
        if not any(2 * (m & r).sum() / max(m.sum() + r.sum(), 1) > DICE_SAME for r in reps):
            reps.append(m)
    return len(reps)


def run_case(name, t, n_samples, seed=0):
    frames, truth = make(name, seed)
    cost = FrameCost(frames, truth, t, load_config())
    d = cost.basis.dim
    H = hessian(cost, np.zeros(d), cost.steps)
    cov = covariance_from_hessian(H, floor=1.0 / (25.0 * np.max(cost.steps) ** 2))  # at most 5x the noise std
    L = np.linalg.cholesky(cov)
    rows = []
    for s in SCALES:
        rng = np.random.default_rng(seed + s)
        z = rng.normal(size=(n_samples, d))
        sphere = equal_volume_spherical_std(cov, s)
        for label, samples in (("css", s * z @ L.T), ("spherical", sphere * z)):
            phis = [cost.level_set(v) for v in samples]
            raw = [cost.of_phi(p) for p in phis]
            minima = [cost.optimised(p) for p in phis]
            costs = [cost.of_phi(p) for p in minima]
            rows.append(
                {
                    "scale": s,
                    "sampling": label,
                    "minima": distinct([p < 0 for p in minima]),
                    "median_minimum": float(np.median(costs)),
                    "median_sample": float(np.median(raw)),
                }
            )
            print(
                f"{name} scale {s} {label:9s} minima {rows[-1]['minima']:3d}  median cost of minima "
                f"{rows[-1]['median_minimum']:.3f}  of samples {rows[-1]['median_sample']:.3f}",
                flush=True,
            )
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    lines = [
        "| frame | scale | sampling | distinct minima | median cost of minima | median cost of samples |",
        "|---|---|---|---|---|---|",
    ]
    for name, t, label in CASES:
        for r in run_case(name, t, args.samples):
            lines.append(
                f"| {label} | {r['scale']} | {r['sampling']} | {r['minima']} | {r['median_minimum']:.2f} "
                f"| {r['median_sample']:.2f} |"
            )
    text = "\n".join([f"{args.samples} samples per row; costs are the tracker's (energy / sigma_obs^2).", "", *lines])
    print("\n" + text)
    if args.markdown:
        args.markdown.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
