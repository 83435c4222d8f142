"""The plots of ``pfseg sysid``: the spatial power spectrum and K over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_psd_plot(path: Path, result: dict):
    """The deformation's power per harmonic (log scale), f_min and the residual share above it marked."""
    plt = _pyplot()
    freq = np.asarray(result["psd"]["freq"])
    power = np.asarray(result["psd"]["power"])
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    shown = power > 0
    ax.semilogy(freq[shown], power[shown], "-o", ms=2.5, lw=1, color="tab:blue", label="power (Bartlett average)")
    f_min = result["f_min"]
    above = freq > f_min + 1e-12
    ax.fill_between(
        freq[above & shown],
        power[above & shown],
        color="tab:red",
        alpha=0.25,
        label=f"power above f_min: <= {100 * result['residual']:.3g} % of the total",
    )
    ax.axvline(f_min, color="tab:red", lw=1.2, ls="--", label=f"f_min = {f_min:.4f}  ->  K = {result['K']}")
    ax.set_xlim(0, min(0.5, max(4 * f_min, 0.05)))
    ax.set_xlabel("spatial frequency (cycles per contour point)")
    ax.set_ylabel("power")
    ax.set_title(
        f"deformation spectrum ({result['signal']} signal, M = {result['M']} points, {result['frames']} frames)"
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_k_plot(path: Path, result: dict):
    """K of the sliding window centred on each frame, with the detected changes."""
    plt = _pyplot()
    ks = result["k_over_time"]
    t = [i for i, k in enumerate(ks) if k is not None]
    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    ax.plot(
        t, [ks[i] for i in t], "-", color="tab:blue", label=f"K of {result['window']} deformations around each frame"
    )
    ax.axhline(result["K"], color="grey", lw=1, ls=":", label=f"K of the whole sequence = {result['K']}")
    for n, c in enumerate(result["changes"]):
        ax.axvline(c, color="tab:red", lw=1.2, ls="--", label="detected change" if n == 0 else None)
    ax.set_xlim(0, max(result["frames"] - 1, 1))
    ax.set_xlabel("frame")
    ax.set_ylabel("K")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
