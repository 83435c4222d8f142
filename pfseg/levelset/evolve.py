"""Narrow-band level-set evolution under the energies of :mod:`pfseg.levelset.energy`."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import kernels
from .energy import Flow, edge_map, potential_scale, region_stats
from .sdf import drop_specks, reinitialise

SCHEMES = ("narrow", "sparse")


def band_indices(phi, width):
    """Row and column indices (int64) of the pixels with |phi| < width."""
    return kernels.band_of(np.ascontiguousarray(phi, dtype=np.float64), float(width))


def evolve(
    phi,
    image,
    flow: Flow,
    iterations,
    band_width=4.0,
    dt=0.4,
    reinit_every=5,
    edges=None,
    anchor=None,
    anchor_weight=0.0,
    reinit_start=True,
    speck_area=0.0,
    hold=None,
    scheme="narrow",
    settle_share=0.0,
    settle_min_px=2,
    return_steps=False,
):
    """Evolve a level set by gradient descent on the flow's energy, in a narrow band.

    Parameters
    ----------
    phi : (M, N) ndarray
        Initial level set, negative inside (any function with the right zero level).
    image : (M, N) ndarray
        Frame, float in [0, 1].
    flow : Flow
    iterations : int
        Number of steps.
    band_width : float
        Half width of the evolved band in pixels.
    dt : float
        Time step; speeds are at most about one pixel per unit time.
    reinit_every : int
        Steps between reinitialisations (and band and statistics updates).
    edges : tuple of three (M, N) ndarrays, optional
        Precomputed :func:`edge_map` of ``image``.
    anchor : (M, N) ndarray, optional
        Level set to pull towards (default: the starting level set).
    anchor_weight : float
        Weight of the pull ``anchor_weight * (phi - anchor)`` (mode
        tracking's ``d^2(C, C_hat) / Delta_r``).
    reinit_start : bool
        Reinitialise ``phi`` first; pass False when it already is a signed
        distance out to ``max(band_width, flow.stats_band + 1)``.
    speck_area : float
        Inside components and holes smaller than this many pixels are
        dropped at the end (noise grows them; see :func:`drop_specks`).
    hold : (M, N) bool ndarray, optional
        Pixels without evidence (:func:`~pfseg.levelset.energy.unexplained`):
        there only the anchor's pull moves the contour, neither the image
        nor the length term.
    scheme : {'narrow', 'sparse'}
        ``'narrow'``: the band moves, exact distances every ``reinit_every`` steps; ``'sparse'``: the
        zero layer moves (:mod:`~pfseg.levelset.kernels.sparse`), one exact distance at the end
        (updating statistics: one every ``reinit_every`` steps).
    settle_share, settle_min_px : float, int
        With ``settle_share`` > 0 (narrow band only), stop before ``iterations`` once the region
        settles: fewer than ``max(settle_min_px, settle_share * area)`` pixels changed side over
        the last ``reinit_every`` steps (a descent run to convergence).
    return_steps : bool
        Also return the number of steps run.

    Returns
    -------
    (M, N) float64 ndarray
        The evolved level set, a signed distance within ``max(band_width, flow.stats_band + 1)``
        of its zero level and clamped beyond; with ``return_steps``, (it, steps run).
    """
    if settle_share > 0 and scheme != "narrow":
        raise ValueError(f"settle_share needs scheme='narrow', got {scheme!r}")
    a = _prepared(phi, image, flow, iterations, band_width, dt, reinit_every, edges, anchor, anchor_weight,
                  reinit_start, hold, scheme)  # fmt: skip
    settle = (float(settle_share), int(settle_min_px))
    out = _run(a, flow, iterations, band_width, reinit_every, anchor_weight, speck_area, scheme, settle)
    return out if return_steps else out[0]


def _run(a, flow, iterations, band_width, reinit_every, anchor_weight, speck_area, scheme, settle):
    """:func:`evolve` on prepared inputs, by scheme and statistics; (phi, steps run)."""
    if flow.stats == "fixed":
        # the means never change: the whole evolution is one compiled call, free of the GIL
        c_in, c_out, spread = region_stats(a.image, a.phi, flow)
        scale, norm = potential_scale(flow, c_in, c_out, spread)
        if scheme == "sparse":
            return _sparse(a, flow, c_in, c_out, scale, norm, anchor_weight, iterations, speck_area), iterations
        return kernels.evolve_fixed(
            a.phi, a.image, *a.edges, c_in, c_out, a.code, scale, norm, flow.w_region, flow.w_edge, flow.mu,
            flow.balloon, a.anchor, float(anchor_weight), a.hold, a.dt, float(band_width), float(a.reach),
            int(iterations), int(reinit_every), float(speck_area), *settle,
        )  # fmt: skip
    if scheme == "sparse":
        return _sparse_updating(a, flow, iterations, reinit_every, anchor_weight, speck_area), iterations
    return _evolve_updating(a, flow, iterations, band_width, reinit_every, anchor_weight, speck_area, settle)


def _sparse(a, flow, c_in, c_out, scale, norm, anchor_weight, iterations, speck_area):
    """One compiled sparse-field evolution of ``a.phi`` with the given means."""
    return kernels.evolve_sparse(
        a.phi, a.image, *a.edges, c_in, c_out, a.code, scale, norm, flow.w_region, flow.w_edge, flow.mu,
        flow.balloon, a.anchor, float(anchor_weight), a.hold, a.dt, float(a.reach), int(iterations),
        float(speck_area),
    )  # fmt: skip


def _sparse_updating(a, flow, iterations, reinit_every, anchor_weight, speck_area):
    """:func:`evolve` on the sparse field with region means measured again every ``reinit_every`` steps."""
    phi, done = a.phi, 0
    while True:  # at least once: with no steps the specks are still dropped, as the narrow band does
        steps = min(reinit_every, iterations - done)
        done += steps
        last = done >= iterations
        c_in, c_out, spread = region_stats(a.image, phi, flow)
        scale, norm = potential_scale(flow, c_in, c_out, spread)
        phi = _sparse(replace(a, phi=phi), flow, c_in, c_out, scale, norm, anchor_weight, steps,
                      speck_area if last else 0.0)  # fmt: skip
        if last:
            return phi


def _evolve_updating(a, flow, iterations, band_width, reinit_every, anchor_weight, speck_area, settle):
    """:func:`evolve` with region means measured again at every reinitialisation; (phi, steps run)."""
    phi = a.phi.copy()  # band_steps works in place
    done = 0
    share, min_px = settle
    while done < iterations:
        rows, cols = band_indices(phi, band_width)
        if len(rows) == 0:
            break
        c_in, c_out, spread = region_stats(a.image, phi, flow)
        scale, norm = potential_scale(flow, c_in, c_out, spread)
        steps = min(reinit_every, iterations - done)
        before = phi[rows, cols] < 0 if share > 0 else None
        kernels.band_steps(
            phi, a.image, *a.edges, rows, cols, c_in, c_out, a.code, scale, norm, flow.w_region, flow.w_edge,
            flow.mu, flow.balloon, a.anchor, float(anchor_weight), a.hold, a.dt, a.reach, steps,
        )  # fmt: skip
        done += steps
        phi = np.ascontiguousarray(reinitialise(phi, a.reach))
        if before is not None:
            changed = np.count_nonzero((phi[rows, cols] < 0) != before)
            if changed < max(min_px, share * np.count_nonzero(phi < 0)):
                break
    return (drop_specks(phi, speck_area, a.reach) if speck_area > 0 else phi), done


@dataclass(frozen=True)
class _Inputs:
    """An evolution's arrays as the kernels take them, checked, and its effective time step and reach."""

    image: np.ndarray
    phi: np.ndarray  # C-contiguous, the caller's own array when it already is: no kernel changes it
    edges: tuple  # (g, g_r, g_c), placeholders without an edge term
    code: int  # the potential's kernel code
    dt: float
    reach: float
    anchor: np.ndarray
    hold: np.ndarray


def _prepared(phi, image, flow, iterations, band_width, dt, reinit_every, edges, anchor, anchor_weight,
              reinit_start, hold, scheme) -> _Inputs:  # fmt: skip
    """Validate :func:`evolve`'s arguments and put them in the form its kernels take."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    image = np.ascontiguousarray(image, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    if image.ndim != 2 or image.shape != phi.shape:
        raise ValueError(f"image and phi must be 2-D of the same shape, got {image.shape} and {phi.shape}")
    if iterations < 0 or band_width < 2 or not 0 < dt <= 1 or reinit_every < 1:
        raise ValueError(
            f"need iterations >= 0, band_width >= 2, 0 < dt <= 1, reinit_every >= 1; "
            f"got {iterations}, {band_width}, {dt}, {reinit_every}"
        )
    if flow.w_edge > 0:
        g, g_r, g_c = edges if edges is not None else edge_map(image, flow.edge_sigma, flow.edge_lambda)
    else:
        g = g_r = g_c = np.zeros((1, 1))
    # The curvature term is a diffusion: keep dt * weight under the explicit-scheme limit.
    diffusion = flow.mu + flow.w_edge
    dt = min(dt, 0.25 / diffusion) if diffusion > 0 else dt
    # phi must be a true distance out to the statistics band too, or |phi| < stats_band covers the frame
    reach = max(band_width, flow.stats_band + 1.0)
    if reinit_start:
        phi = reinitialise(phi, reach)
    # no copy: the kernels copy what they change (the narrow band's updating evolution copies it itself), and a
    # window-sized copy per particle held the GIL
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    if anchor_weight <= 0:
        anchor = np.zeros((1, 1))
    elif anchor is None:
        anchor = phi
    else:
        anchor = np.ascontiguousarray(anchor, dtype=np.float64)
        if anchor.shape != phi.shape:
            raise ValueError(f"anchor must have the shape of phi {phi.shape}, got {anchor.shape}")
    if hold is None:
        hold = np.zeros((1, 1), dtype=np.uint8)
    else:
        hold = np.ascontiguousarray(hold, dtype=np.uint8)
        if hold.shape != phi.shape:
            raise ValueError(f"hold must have the shape of phi {phi.shape}, got {hold.shape}")
    return _Inputs(image, phi, (g, g_r, g_c), kernels.POTENTIAL_CODES[flow.potential], dt, reach, anchor, hold)
