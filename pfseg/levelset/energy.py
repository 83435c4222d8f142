"""Observation energies of docs/method.md (section 2): region (Chan-Vese), edge (geodesic), mixed.

:class:`Flow` gathers the plain numbers an evolution or an energy
evaluation needs; it knows nothing of config files.  Region statistics are
taken locally (a band or a window around the contour), over the whole
frame, or fixed from a key frame, because a whole-frame mean fails on real
MRI where the background holds tissue of the object's intensity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from . import kernels
from .sdf import sdf_from_mask

STATS_MODES = ("band", "window", "fixed", "global")
MIN_CONTRAST = 0.02
# sigma/tau never fall below this many noise standard deviations, so that at low contrast the
# robust potentials still count the object's own noisy pixels as inliers
NOISE_FACTOR = 2.0
# evidence: the region contrast against the variability left after smoothing at this scale (pixels); white
# noise averages away there, tissue texture and neighbouring structures do not
EVIDENCE_SIGMA = 2.0
# at or above this smoothed contrast-to-noise ratio the image energy has its full weight; below it the weight
# falls as the ratio squared (a Gaussian log-likelihood ratio per pixel grows as CNR^2)
FULL_EVIDENCE_CNR = 3.0
# a smoothed pixel beyond the 1st-99th percentiles of what the key frame showed in and around the region, by
# this many smoothed-noise spreads ...
EXPLAINED_PERCENTILES = (1.0, 99.0)
UNEXPLAINED_MARGIN = 1.0
# ... and at least this share of the contrast ...
UNEXPLAINED_CONTRAST = 0.1
# ... in a connected patch of at least this many pixels (a disk of radius three smoothing widths) ...
UNEXPLAINED_MIN_AREA = int(np.pi * (3 * EVIDENCE_SIGMA) ** 2)
# ... and everything within this many pixels of such a patch (two smoothing widths)
UNEXPLAINED_REACH = 2 * EVIDENCE_SIGMA


@dataclass(frozen=True)
class Flow:
    """Weights and parameters of the energy and of its gradient flow.

    ``w_region`` and ``w_edge`` weight the region and edge terms; ``mu`` the
    length term.  ``potential_scale`` sets sigma/tau of the robust
    potentials as a fraction of the contrast |c_in - c_out|.
    """

    w_region: float = 1.0
    w_edge: float = 0.0
    mu: float = 0.2
    potential: str = "truncated"
    potential_scale: float = 0.5
    stats: str = "band"
    stats_band: float = 6.0
    fixed_means: tuple | None = None
    fixed_spread: float = 0.0
    edge_sigma: float = 1.5
    edge_lambda: float = 0.05
    balloon: float = 0.0

    def __post_init__(self):
        if self.potential not in kernels.POTENTIAL_CODES:
            raise ValueError(f"potential must be one of {list(kernels.POTENTIAL_CODES)}, got {self.potential!r}")
        if self.stats not in STATS_MODES:
            raise ValueError(f"stats must be one of {STATS_MODES}, got {self.stats!r}")
        if self.stats == "fixed" and self.fixed_means is None:
            raise ValueError("stats='fixed' needs fixed_means=(c_in, c_out)")
        if self.w_region < 0 or self.w_edge < 0 or self.mu < 0:
            raise ValueError("w_region, w_edge and mu must be >= 0")


def edge_map(image, sigma, lam):
    """Edge-stopping function ``g = 1 / (1 + (|grad G_sigma * Y| / lam)^2)`` and its gradient.

    Returns
    -------
    g, g_r, g_c : (M, N) float64 ndarrays
    """
    image = np.asarray(image, dtype=np.float64)
    grad = ndimage.gaussian_gradient_magnitude(image, sigma)
    g = 1.0 / (1.0 + (grad / lam) ** 2)
    g_r, g_c = np.gradient(g)
    return g, np.ascontiguousarray(g_r), np.ascontiguousarray(g_c)


def edges_for(image, flow: Flow):
    """The :func:`edge_map` of ``image`` the flow's edge term needs, or None when it has none."""
    return edge_map(image, flow.edge_sigma, flow.edge_lambda) if flow.w_edge > 0 else None


def region_stats(image, phi, flow: Flow):
    """(c_in, c_out, spread) under the flow's statistics mode.

    Means (the Chan-Vese minimisers for a fixed contour).  ``band``: inside/
    outside within ``stats_band`` pixels of the zero level; ``window``:
    inside/outside within the contour's bounding box grown by
    ``stats_band`` plus half its size; ``global``: over the frame;
    ``fixed``: ``flow.fixed_means`` and ``flow.fixed_spread``.  ``spread``
    is the pooled robust (MAD) standard deviation of the pixels about their
    region's mean: the noise level.
    """
    if flow.stats == "fixed":
        c_in, c_out = (float(v) for v in flow.fixed_means or ())  # fixed stats always carry their means
        return c_in, c_out, float(flow.fixed_spread)
    inside = phi < 0
    if flow.stats == "global":
        sel_in, sel_out = inside, ~inside
    else:
        if flow.stats == "band":
            near = np.abs(phi) < flow.stats_band
        else:
            near = np.zeros(phi.shape, dtype=bool)
            rows, cols = np.nonzero(inside)
            if len(rows):
                # grow by the object's own size too, so the window holds enough outside pixels
                m = int(np.ceil(flow.stats_band + 0.5 * max(np.ptp(rows), np.ptp(cols))))
                near[max(rows.min() - m, 0) : rows.max() + m + 1, max(cols.min() - m, 0) : cols.max() + m + 1] = True
        sel_in, sel_out = inside & near, ~inside & near
    return means_and_spread(image, sel_in, sel_out)


def means_and_spread(image, sel_in, sel_out):
    """Means of two pixel sets and their pooled robust standard deviation."""
    fallback = float(image.mean())
    c_in = float(image[sel_in].mean()) if sel_in.any() else fallback
    c_out = float(image[sel_out].mean()) if sel_out.any() else fallback
    residuals = np.concatenate([image[sel_in] - c_in, image[sel_out] - c_out])
    spread = 1.4826 * float(np.median(np.abs(residuals - np.median(residuals)))) if len(residuals) else 0.0
    return c_in, c_out, spread


def _smoothed_sets(image, mask, band):
    """The image smoothed by ``EVIDENCE_SIGMA`` and the inside / outside pixel sets of :func:`smoothed_stats`."""
    mask = np.asarray(mask, bool)
    smooth = ndimage.gaussian_filter(np.asarray(image, dtype=np.float64), EVIDENCE_SIGMA)
    phi = sdf_from_mask(mask)
    inside = phi < -EVIDENCE_SIGMA
    if inside.sum() < 10:
        inside = mask
    outside = (phi > EVIDENCE_SIGMA) & (phi < EVIDENCE_SIGMA + band)
    return smooth, inside, outside


def smoothed_stats(image, mask, band=6.0):
    """(c_in, c_out, spread) of the image smoothed by ``EVIDENCE_SIGMA`` pixels, around a region.

    The inside pixels deeper than ``EVIDENCE_SIGMA`` and the outside pixels
    between that and ``EVIDENCE_SIGMA + band`` pixels from the contour give
    two means and their pooled robust spread (a small or thin region counts
    all of its pixels).  None when either set is empty.
    """
    smooth, inside, outside = _smoothed_sets(image, mask, band)
    if not inside.any() or not outside.any():
        return None
    return means_and_spread(smooth, inside, outside)


def evidence(image, mask, band=6.0):
    """Smoothed contrast-to-noise ratio of a region against the band around it: how much the image says.

    ``|c_in - c_out| / spread`` of :func:`smoothed_stats` (inf for a
    noise-free image).  On the benchmark's synthetic sequences (white
    noise, CNR 0.7-4 per pixel) it is 5-13; on AAL structures of the Colin27
    T1 (putamen, caudate, thalamus, hippocampus) 0.1-1.3, where grey matter
    borders grey matter and the outside holds darker and brighter tissue.
    """
    stats = smoothed_stats(image, mask, band)
    if stats is None:
        return float("inf")
    c_in, c_out, spread = stats
    return abs(c_in - c_out) / spread if spread > 0 else float("inf")


@dataclass(frozen=True)
class Explained:
    """The smoothed intensities a key frame showed in and around its region: what needs no occluder to explain.

    ``lo``/``hi`` bound them (either may be infinite: not looked past);
    ``margin`` is how far beyond a smoothed pixel must lie to be unexplained.
    """

    lo: float
    hi: float
    margin: float


def explained_range(image, mask, band=6.0, beyond_inside=True):
    """The :class:`Explained` range of a key frame: the 1st-99th percentiles of its smoothed inside and outside.

    Pixels as in :func:`smoothed_stats`.  The outside of a real region is
    rarely one tissue (grey clutter against the outline and a bright
    background behind it): all of what the key frame shows around the
    region is explained, not just values near the outside mean.  The margin
    is ``UNEXPLAINED_MARGIN`` smoothed-noise spreads, at least
    ``UNEXPLAINED_CONTRAST`` of the contrast.  ``beyond_inside=False`` does
    not look past the inside's side: for a key region thinner than the
    smoothing, partial volume pulls its inside towards the outside, and the
    object's own pixels lie beyond them.  None when a pixel set is empty.
    """
    smooth, inside, outside = _smoothed_sets(image, mask, band)
    if not inside.any() or not outside.any():
        return None
    c_in, c_out, spread = means_and_spread(smooth, inside, outside)
    q_in = np.percentile(smooth[inside], EXPLAINED_PERCENTILES)
    q_out = np.percentile(smooth[outside], EXPLAINED_PERCENTILES)
    lo, hi = float(min(q_in[0], q_out[0])), float(max(q_in[1], q_out[1]))
    if not beyond_inside:
        lo, hi = (lo, np.inf) if c_in > c_out else (-np.inf, hi)
    return Explained(lo, hi, max(UNEXPLAINED_MARGIN * spread, UNEXPLAINED_CONTRAST * abs(c_in - c_out)))


def unexplained(image, explained: Explained):
    """Pixels no region explains: smoothed, they lie beyond the key frame's :class:`Explained` range.

    ``image`` is smoothed by ``EVIDENCE_SIGMA`` pixels.  A mix of object and
    surroundings (a blurred boundary, a partial-volume pixel) lies within
    the range, so only something new - an occluder darker or brighter than
    all the key frame showed, a flash - is beyond it.

    Returns
    -------
    (M, N) bool ndarray
    """
    smooth = ndimage.gaussian_filter(np.asarray(image, dtype=np.float64), EVIDENCE_SIGMA)
    found = (smooth < explained.lo - explained.margin) | (smooth > explained.hi + explained.margin)
    if not found.any():
        return found
    # noise alone crosses the margin now and then, in blobs about a smoothing width across; an occluder is larger
    labels, n = ndimage.label(found)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = sizes >= UNEXPLAINED_MIN_AREA
    keep[0] = False
    found = keep[labels]
    if not found.any():
        return found
    # smoothing pulls an occluder's edge towards its neighbours: its last UNEXPLAINED_REACH pixels are found
    # here too, or they, raw and nearer one mean than the other, wall the contour off from the occluder
    return ndimage.binary_dilation(found, structure=_disk(UNEXPLAINED_REACH))


def _disk(radius):
    r = int(np.ceil(radius))
    y, x = np.mgrid[-r : r + 1, -r : r + 1]
    return y * y + x * x <= radius * radius


def neutralised(image, c_in, c_out, explained: Explained):
    """``image`` with its :func:`unexplained` pixels set to the midpoint of the means, and those pixels.

    At the midpoint any symmetric potential charges a pixel the same inside
    as outside: it pushes the contour neither way and does not favour one
    particle over another, so a contour follows its prior (dynamics, shape
    memory) there.  Left as they are, an occluder's pixels sit nearer one
    mean and, with noise, push the hidden part of the contour out or in.
    """
    out = unexplained(image, explained)
    if not out.any():
        return image, out
    image = np.array(image, dtype=np.float64)
    image[out] = 0.5 * (c_in + c_out)
    return image, out


def rho_array(s, potential, scale):
    """The error potential of :func:`pfseg.levelset.kernels.rho` on an array of residuals (NumPy)."""
    s2 = np.square(np.asarray(s, dtype=np.float64))
    if potential == "squared":
        return s2
    if potential == "lorentzian":
        return np.log1p(s2 / (2.0 * scale * scale))
    if potential == "leclerc":
        return 1.0 - np.exp(-s2 / (scale * scale))
    return np.minimum(s2, scale * scale)


def region_gain(image, c_in, c_out, flow: Flow, spread=0.0):
    """(M, N) what each pixel gains by being inside rather than outside: ``(rho(I - c_out) - rho(I - c_in)) / norm``.

    The region energy's per-pixel difference, in its units (a pixel at
    ``c_in`` gains 1, one at ``c_out`` loses 1; a held pixel, at the
    midpoint, 0): its sum over a region is how much lower the region energy
    of a contour around that region is than with no contour there.
    """
    image = np.asarray(image, dtype=np.float64)
    scale, norm = potential_scale(flow, c_in, c_out, spread)
    return (rho_array(image - c_out, flow.potential, scale) - rho_array(image - c_in, flow.potential, scale)) / norm


def evidence_weight(cnr):
    """Weight of the image energy for a smoothed contrast-to-noise ratio: ``min(1, (cnr / FULL_EVIDENCE_CNR)^2)``."""
    return float(min(1.0, (cnr / FULL_EVIDENCE_CNR) ** 2))


def potential_scale(flow: Flow, c_in, c_out, spread=0.0):
    """sigma/tau of the potential and the normaliser of the region force.

    sigma/tau is ``potential_scale * |c_in - c_out|``, but at least
    ``NOISE_FACTOR * spread``.
    """
    contrast = max(abs(c_in - c_out), MIN_CONTRAST)
    scale = max(flow.potential_scale * contrast, NOISE_FACTOR * spread)
    norm = float(kernels.rho(contrast, kernels.POTENTIAL_CODES[flow.potential], scale))
    return scale, max(norm, 1e-12)


def contour_length_and_edge(phi, g=None):
    """Length of the zero level of ``phi`` and, with ``g``, the integral of g along it."""
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if g is None:
        length, _ = kernels.length_and_edge(phi, np.zeros((1, 1)), False)
        return float(length), 0.0
    length, edge = kernels.length_and_edge(phi, np.ascontiguousarray(g, dtype=np.float64), True)
    return float(length), float(edge)


def energy(image, phi, flow: Flow, band=None, means=None, edges=None, window=None, hold=None):
    """Total energy E(Y, C) of the zero level of ``phi`` on ``image``.

    ``E = w_region * sum_band rho / norm + mu * length + w_edge * integral g ds``,
    the region sum taken over pixels within ``band`` (default
    ``flow.stats_band``) of the contour so that it is local like the
    statistics, or over the fixed ``window`` (r0, r1, c0, c1) when given:
    compare different contours on one window, since a band sum grows with
    the contour's length.  ``means`` is an optional (c_in, c_out, spread)
    to use instead of measuring them.  ``hold`` (M, N), non-zero where the
    image has no evidence (the :func:`neutralised` pixels): their region
    cost, the same inside and outside, and the length there are left out,
    so that a contour hidden by an occluder is not charged for keeping its
    length while the image cannot say where it runs.

    Returns
    -------
    dict with ``total``, ``region``, ``length``, ``edge``, ``c_in``, ``c_out``.
    """
    image = np.ascontiguousarray(image, dtype=np.float64)
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if image.shape != phi.shape:
        raise ValueError(f"image and phi must have the same shape, got {image.shape} and {phi.shape}")
    band = flow.stats_band if band is None else band
    c_in, c_out, spread = region_stats(image, phi, flow) if means is None else means
    scale, norm = potential_scale(flow, c_in, c_out, spread)
    region = 0.0
    if flow.w_region > 0:
        code = kernels.POTENTIAL_CODES[flow.potential]
        if window is None:
            region = kernels.region_energy(image, phi, c_in, c_out, code, scale, float(band)) / norm
        else:
            r0, r1, c0, c1 = (int(v) for v in window)
            region = kernels.window_energy(image, phi, c_in, c_out, code, scale, r0, r1, c0, c1) / norm
    if hold is not None and region > 0:
        # a held pixel holds the midpoint of the means and costs the same inside and outside: leave it out, so
        # the fit is that of what the image shows
        held = np.asarray(hold, bool)
        if window is None:
            n_held = int((held & (np.abs(phi) < band)).sum())
        else:
            r0, r1, c0, c1 = (int(v) for v in window)
            n_held = int(held[r0:r1, c0:c1].sum())
        code = kernels.POTENTIAL_CODES[flow.potential]
        region = max(region - n_held * kernels.rho(0.5 * abs(c_in - c_out), code, scale) / norm, 0.0)
    g = None
    if flow.w_edge > 0:
        g = edges[0] if edges is not None else edge_map(image, flow.edge_sigma, flow.edge_lambda)[0]
    if hold is None:
        length, edge = contour_length_and_edge(phi, g)
    else:  # the length where the image shows the contour: the integral of 1 - hold along it
        length = contour_length_and_edge(phi, 1.0 - np.asarray(hold, dtype=np.float64))[1]
        edge = contour_length_and_edge(phi, g)[1] if g is not None else 0.0
    total = flow.w_region * region + flow.mu * length + flow.w_edge * edge
    return {
        "total": float(total),
        "region": float(region),
        "length": length,
        "edge": edge,
        "c_in": c_in,
        "c_out": c_out,
    }
