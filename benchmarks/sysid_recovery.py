"""System identification on mask sequences whose deformation is known, over many seeds (`make bench-sysid`).

    python -m benchmarks.sysid_recovery [--seeds 5] [--markdown FILE]

Each sequence is a disk of radius 60 on 256 x 256 whose radius carries
harmonics 2..kmax; the velocity of each harmonic's coefficient is AR(1)
with coefficient ``phi`` (:func:`star_masks`).  For kmax in (3, 5, 8) and
phi in (0.3, 0.7), every seed is identified with the defaults
(``residual`` 0.05) and counted as recovered when K is within 2 of
2 kmax and the AR(1) coefficient of the two strongest retained harmonics
is within 0.2 of phi.  A second experiment switches from 3 to 8 harmonics
at frame 40 of 80 and reports where sysid puts the change.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pfseg.sysid import identify

from .markdown import emit

KMAX = (3, 5, 8)
PHI = (0.3, 0.7)
N_FRAMES = 50
SWITCH = (40, 8)
K_TOLERANCE = 2
AR_TOLERANCE = 0.2


def star_masks(T, kmax, phi, shape=(256, 256), R0=60.0, speed=1.5, seed=0, kmin=2, switch=None):
    """Radius R0 + sum_k Re(a_k e^{-ik theta}); the velocity of every a_k in kmin..kmax is AR(1) with ``phi``.

    ``speed`` is the RMS deformation velocity in pixels per frame (shared by
    the harmonics); a weak pull back (0.9) keeps the shape near a disk over
    long sequences.  ``switch=(frame, kmax2)``: from that frame on the
    harmonics go up to kmax2.
    """
    rng = np.random.default_rng(seed)
    rr, cc = np.mgrid[: shape[0], : shape[1]].astype(float)
    y, x = rr - shape[0] / 2, cc - shape[1] / 2
    theta, rad = np.arctan2(y, x), np.hypot(y, x)
    top = max(kmax, switch[1] if switch else 0)
    a = np.zeros(top + 1, complex)
    u = np.zeros(top + 1, complex)
    masks = []
    for t in range(T):
        km = kmax if switch is None or t < switch[0] else switch[1]
        k = np.arange(top + 1)
        band = (k >= kmin) & (k <= km)
        sigma = speed * np.sqrt(1 - phi**2) / np.sqrt(band.sum())  # stationary RMS velocity = speed
        noise = (rng.normal(size=top + 1) + 1j * rng.normal(size=top + 1)) * sigma / np.sqrt(2)
        u = phi * u + np.where(band, noise, 0)
        a = 0.9 * a + u
        r = R0 + sum((a[j] * np.exp(-1j * j * theta)).real for j in range(kmin, top + 1))
        masks.append(rad <= r)
    return np.array(masks)


def recovered(out, kmax, phi) -> bool:
    """K within ``K_TOLERANCE`` of 2 kmax and the two strongest harmonics' AR(1) within ``AR_TOLERANCE`` of phi."""
    strongest = [m for m in out["ar"] if 2 <= m["harmonic"] <= kmax][:2]
    return (
        abs(out["K"] - 2 * kmax) <= K_TOLERANCE
        and bool(strongest)
        and all(abs(m["coefficients"][0] - phi) <= AR_TOLERANCE for m in strongest)
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per (kmax, phi)")
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    lines = [
        f"Known harmonics 2..kmax with AR(1) velocities (256 x 256, radius 60, {N_FRAMES} frames), "
        f"{args.seeds} seeds each; recovered = K within {K_TOLERANCE} of 2 kmax and the strongest harmonics' "
        f"AR(1) within {AR_TOLERANCE}.",
        "",
        "| kmax | phi | K per seed | recovered |",
        "|---|---|---|---|",
    ]
    total = hits = 0
    for kmax in KMAX:
        for phi in PHI:
            ks, ok = [], 0
            for seed in range(args.seeds):
                out = identify(star_masks(N_FRAMES, kmax, phi, seed=seed), residual=0.05)
                ks.append(out["K"])
                ok += recovered(out, kmax, phi)
            total, hits = total + args.seeds, hits + ok
            lines.append(f"| {kmax} | {phi} | {', '.join(map(str, ks))} | {ok}/{args.seeds} |")
    lines += ["", f"recovered in {hits} of {total} runs", ""]
    changes = []
    for seed in range(args.seeds):
        out = identify(star_masks(80, 3, 0.5, seed=seed, switch=SWITCH), residual=0.05, window=16)
        changes.append(out["changes"])
    lines.append(
        f"switch from 3 to {SWITCH[1]} harmonics at frame {SWITCH[0]} of 80 (window 16), changes found per seed: "
        + "; ".join(", ".join(map(str, c)) or "none" for c in changes)
    )
    emit("\n".join(lines), args.markdown)


if __name__ == "__main__":
    main()
