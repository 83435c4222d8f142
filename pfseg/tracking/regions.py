"""What the particle filter does to its particles' regions, apart from the filter loop.

Grouping into modes, the estimate from the weighted particles, the frames
the particles see, and the clean-up of a moved or mode-tracked level set.
Knows nothing of configs or random generators.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..levelset import extract_contours, kernels, reinitialise, sdf_from_mask
from ..levelset.energy import neutralised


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


# the particles' frames are smoothed by at most a third of the key region's inscribed radius, so a thin
# region (a sliver a few pixels across) keeps its contrast
PRESMOOTH_SHARE = 1.0 / 3.0


def presmooth_sigma(mask, largest):
    """Gaussian std (pixels) of the frames the particles see: ``largest``, or less for a thin key region.

    Smoothing by about a pixel takes the per-pixel noise down ~3.5x, so an
    occluder or clutter whose mean differs from the object's by half the
    contrast no longer passes for the object pixel by pixel (on the
    development seeds of the robust benchmark: occluder 0.72 -> 0.96 mean
    Dice, look-alike 0.89 -> 0.92, clutter 0.85 -> 0.88).
    """
    if largest <= 0:
        return 0.0
    inscribed = -float(sdf_from_mask(mask).min())  # the largest distance from the outline inside the region
    return float(min(largest, PRESMOOTH_SHARE * max(inscribed, 0.0)))


def presmoothed(image, sigma):
    """``image`` smoothed by a Gaussian of ``sigma`` pixels (itself when ``sigma`` is 0)."""
    if sigma <= 0:
        return image
    return ndimage.gaussian_filter(np.asarray(image, dtype=np.float64), sigma)


def moved_without_specks(basis, phi, v, reach, speck_area):
    """``phi`` moved by the basis state ``v``, without the specks the move can leave.

    A normal move with a large displacement can leave islands of a few
    pixels just outside the contour (about half the particles of a frame
    on an occluder sequence); mode tracking then grew some into components
    of their own.  Their pixels are put just across the zero level (the
    evolution's reinitialisation makes them exact).
    """
    moved = basis.apply(phi, v, reach)
    kernels.flip_specks(moved, speck_area)
    return moved


def moved_each(basis, previous, states, reach, speck_area, map_fn) -> list:
    """:func:`moved_without_specks` of ``previous[i]`` by ``states[i]`` for every particle, through ``map_fn``.

    Each slot of ``previous`` is let go once its particle is moved, so a
    level set shared by several particles is freed after the last of them
    (the frame's peak memory held the parents' copies and the moved ones
    at once: 27 MB each for 64 particles on a radius-80 object's window).
    """

    def move(i):
        phi, previous[i] = previous[i], None
        return moved_without_specks(basis, phi, states[i], reach, speck_area)

    return map_fn(move, range(len(previous)))


def drop_unsupported(phi, sampled, reach):
    """``phi`` without the inside components that lie mostly outside the sampled region, reinitialised.

    Mode tracking may grow an island beside the contour (noise, a bright
    neighbour within the band); kept, it drifted towards clutter over the
    following frames and carried the window and the estimate with it.  A
    region that splits keeps both halves: each lies in the sampled region.
    """
    drop, count = kernels.unsupported_components(phi, np.ascontiguousarray(sampled, dtype=np.float64))
    if count == 0:
        return phi
    return reinitialise(np.where(drop, 0.5, phi), reach)


def symmetric_difference(phi, other, hold=None):
    """d^2 between two contours: the area in pixels of the symmetric difference of their regions.

    With ``hold`` (uint8, non-zero where the image shows nothing) only the
    seen pixels count: where an occluder hides the contour, neither the
    data nor a move of the contour can be told apart, so they cost nothing.
    """
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    other = np.ascontiguousarray(other, dtype=np.float64)
    if hold is None:
        return float(kernels.sign_differences(phi, other))
    return float(kernels.seen_sign_differences(phi, other, np.ascontiguousarray(hold, dtype=np.uint8)))


def centroid(phi):
    """(row, column) centroid of the region ``phi < 0``; None when it is empty."""
    n, sr, sc, _, _, _ = kernels.region_moments(np.ascontiguousarray(phi, dtype=np.float64))
    return np.array([sr, sc]) / n if n else None


def particle_polygons(phi, origin):
    """Closed zero-level polygons of one particle (last vertex not repeated), in frame coordinates."""
    return [c[:-1] + origin for c in extract_contours(phi) if len(c) >= 4]


def held_share(estimate, window, hold):
    """Share of the last estimate's outline on ``hold`` pixels (no evidence there); 0 without them.

    ``estimate`` is the last estimate's level set on the whole frame,
    ``hold`` (on ``window``) the pixels no region explains, or None.
    """
    if hold is None:
        return 0.0
    est = np.ascontiguousarray(estimate[window.slices])
    length, held = kernels.length_and_edge(est, np.ascontiguousarray(hold, dtype=np.float64), True)
    return float(held / length) if length > 0 else 0.0


def remembered_size(size, area, share):
    """The believed area after an estimate of ``area`` whose outline is ``share`` unseen (geometric blend).

    Where the image shows the outline the estimate sets the size; where an
    occluder hides it the size is kept, so the hidden part is not lost
    along with the view of it.
    """
    if area <= 0:
        return size
    if size <= 0:
        return area
    return float(np.exp((1.0 - share) * np.log(area) + share * np.log(size)))


def neutral_frame(frame, flow, explained):
    """The frame with what the key frame did not show (an occluder) made neutral, and those pixels (uint8 or None).

    There the hidden contour follows its prior (``energy.occlusion``); ``explained`` is the key frame's
    :class:`~pfseg.levelset.energy.Explained` range, None when the occlusion handling is off.
    """
    if explained is None:
        return frame, None
    frame, hold = neutralised(frame, *flow.fixed_means, explained)
    return frame, (hold.astype(np.uint8) if hold.any() else None)
