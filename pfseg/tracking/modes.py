"""The weighted cloud's modes and its weighted median: what the estimate and css read of the particles."""

from __future__ import annotations

import numpy as np

from ..levelset import kernels


def mode_groups(regions, W, dice_same=0.9, areas=None):
    """Particles grouped by agreement of their regions (Dice > dice_same), heaviest first: [(rep, members)].

    ``regions`` is (N, M, N') level sets (negative inside) or masks; ``areas``
    their pixel counts when already known.  Each group is represented by its
    heaviest particle.
    """
    regions = np.where(regions, -1.0, 1.0) if regions.dtype == bool else np.ascontiguousarray(regions, np.float64)
    if areas is None:
        areas = (regions < 0).reshape(len(regions), -1).sum(axis=1)
    groups = []
    for i in np.argsort(-W, kind="stable"):
        for rep, members in groups:
            total = areas[i] + areas[rep]
            # Dice = 2 |A & B| / (|A| + |B|) = 1 - |A ^ B| / (|A| + |B|)
            if total - kernels.sign_differences(regions[i], regions[rep]) > dice_same * max(total, 1):
                members.append(int(i))
                break
        else:
            groups.append((int(i), [int(i)]))
    return sorted(groups, key=lambda g: -W[g[1]].sum())


def distinct_modes(regions, W, dice_same=0.9, min_weight=0.02, areas=None):
    """Number of groups of particles whose regions agree (Dice > dice_same), holding at least min_weight."""
    return int(sum(W[members].sum() >= min_weight for _, members in mode_groups(regions, W, dice_same, areas)))


def weighted_median(values, W):
    """The value below which half the weight lies (the smallest such value)."""
    order = np.argsort(values, kind="stable")
    cum = np.cumsum(W[order])
    return float(np.asarray(values)[order][min(int(np.searchsorted(cum, 0.5 * cum[-1])), len(order) - 1)])
