"""Covariance scaled sampling for the particle tracker: the distinct minima of each frame as its posterior.

``tracker.proposal: css`` (docs/method.md) follows Sminchisescu & Triggs:

1. the next step draws from a Gaussian mixture over the basis state, one
   component per mode of the last frame, its posterior covariance carried
   by the dynamics and inflated by ``css_scale`` (the inflation is there to
   reach the next basin);
2. every sample is optimised to its minimum: mode tracking to convergence,
   without the PF-MT pull towards the sample (:mod:`.particle_work`);
3. samples whose optimised regions agree (Dice > 0.9) are one minimum;
4. each minimum is weighed by its posterior mass, a Laplace approximation:
   the height at the minimum, ``exp(-cost / sigma_obs^2)``, times the volume
   of its covariance, ``sqrt(det Sigma)``, times the weight of the last
   frame's mode its best sample was drawn from (the temporal prior); the
   ``css_max_modes`` highest (by height and prior, before the volumes are
   measured) are kept, the particles of a minimum share its mass, the rest
   weigh nothing;
5. the kept minima, with the covariances of their Hessians, are the next
   step's mixture.

The optimisation, not a p/q weight, decides where a sample ends.  The
mixture and its densities are in :mod:`pfseg.smc.css`; this module measures
the modes on the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import energy, kernels
from ..smc.css import GaussianMixture, covariance_from_hessian, hessian
from .modes import mode_groups

DICE_SAME_MINIMUM = 0.9  # optimised regions this close are one minimum
LOCAL_STATS = ("fixed", "band")  # region statistics a crop around the contour leaves unchanged
PRUNE_NATS = 30.0  # a minimum this far below the highest in height weighs nothing whatever its volume


@dataclass(frozen=True)
class CssSettings:
    """``tracker.css_*`` and the AR coefficient the modes' means are carried by."""

    scale: float  # css_scale: inflation of the posterior std
    max_spread: float  # css_max_spread: no direction's inflated std beyond this many noise std
    max_modes: int  # css_max_modes
    ar_coef: float


@dataclass(frozen=True)
class CssModes:
    """The kept minima of one frame.

    Attributes
    ----------
    reps : (m,) int ndarray
        The particle whose contour is each minimum: its member of greatest
        height (``-cost / sigma_obs^2`` plus its prior component's log weight).
    members : tuple of m int ndarrays
        The particles that reached each minimum.
    log_mass : (m,) ndarray
        Normalised log posterior masses.
    posterior : (m, d, d) ndarray
        Each minimum's posterior covariance over the basis state.
    """

    reps: np.ndarray
    members: tuple
    log_mass: np.ndarray
    posterior: np.ndarray

    def particle_log_weights(self, n):
        """(n,) log-weights: a minimum's mass shared by its particles, -inf for the particles of pruned minima."""
        lw = np.full(n, -np.inf)
        for members, mass in zip(self.members, self.log_mass):
            lw[members] = mass - np.log(len(members))
        return lw

    def mixture(self, v, std, ar_coef):
        """The next step's proposal: each minimum's state and covariance carried one step by the dynamics.

        ``v`` (N, d) are the particles' basis states, ``std`` (d,) the
        dynamics' noise: mean ``a v_rep``, covariance ``a^2 Sigma + Sigma_s``.
        """
        means = ar_coef * np.asarray(v)[self.reps]
        covs = ar_coef**2 * self.posterior + np.diag(np.asarray(std) ** 2)[None]
        return GaussianMixture(means, covs, self.log_mass.copy())


def found_modes(frame, flow, edges, hold, phis, costs, prior_log_w, std, scale, basis, reach, css: CssSettings, map_fn):
    """Steps 3-4: the optimised particles merged into minima, each weighed by its Laplace mass.

    Parameters
    ----------
    frame : (M, N) ndarray
        The frame on the step's window; ``hold`` the pixels an occluder
        hides there (or None), left out of the Hessian's energy as they are
        out of the particles' costs.
    phis : (N, M, N) ndarray
        The optimised level sets; ``costs`` (N,) their costs (energy and
        shape terms, in pixels).
    prior_log_w : (N,) ndarray
        Log weight of the last frame's mode each particle was drawn from.
    std : (d,) ndarray
        The dynamics' noise std: the finite-difference steps, and the prior
        precision added to the Hessian.
    scale : float
        sigma_obs^2.
    map_fn : callable
        ``map_fn(fn, items)`` maps over the tracker's workers.

    The Hessian is the image energy's (forward differences in the basis,
    at the minimum's contour) plus the dynamics' prior precision, its
    eigenvalues floored so that, inflated by ``css.scale``, no direction's
    std exceeds ``css.max_spread`` noise std.
    """
    costs = np.asarray(costs, dtype=float)
    height = -costs / scale + np.asarray(prior_log_w, dtype=float)
    phis = np.asarray(phis)
    groups = mode_groups(phis, np.exp(height - height.max()), DICE_SAME_MINIMUM)
    # each group is represented by its highest member: its minimum; the highest minima are kept, and a minimum
    # PRUNE_NATS below the highest is dropped before its Hessian is measured (no volume makes up e^-30)
    groups = sorted(groups, key=lambda g: -height[g[0]])[: css.max_modes]
    groups = [g for g in groups if height[g[0]] >= height[groups[0][0]] - PRUNE_NATS]
    floor = (css.scale / (css.max_spread * float(np.max(std)))) ** 2
    reps, members, log_mass, posterior = [], [], [], []
    for rep, group in groups:
        # region statistics measured over the window or the frame would change on a crop
        local = flow.stats in LOCAL_STATS
        box = _hessian_box(phis[rep], basis, std, reach) if local else (0, frame.shape[0], 0, frame.shape[1])
        crop = (slice(box[0], box[1]), slice(box[2], box[3]))
        rep_phi, rep_frame = np.ascontiguousarray(phis[rep][crop]), np.ascontiguousarray(frame[crop])
        rep_edges = None if edges is None else tuple(np.ascontiguousarray(a[crop]) for a in edges)
        rep_hold = None if hold is None else np.ascontiguousarray(hold[crop])
        window = (0, rep_frame.shape[0], 0, rep_frame.shape[1])

        def cost(points, rep_phi=rep_phi, rep_frame=rep_frame, rep_edges=rep_edges, rep_hold=rep_hold, window=window):
            def one(x):
                moved = basis.apply(rep_phi, x, reach)
                e = energy(rep_frame, moved, flow, edges=rep_edges, window=window, hold=rep_hold)
                return e["total"] / scale

            return np.array(map_fn(one, points))

        H = hessian(cost, np.zeros(basis.dim), std, scheme="forward")
        cov = covariance_from_hessian(H + np.diag(1.0 / np.asarray(std) ** 2), floor)
        reps.append(rep)
        members.append(np.array(group))
        log_mass.append(height[rep] + 0.5 * np.linalg.slogdet(cov)[1])
        posterior.append(cov)
    lm = np.array(log_mass)
    return CssModes(np.array(reps), tuple(members), lm - np.logaddexp.reduce(lm), np.array(posterior))


def _hessian_box(phi, basis, std, reach):
    """(r0, r1, c0, c1): the region of ``phi`` grown by as far as the finite-difference points move it, plus reach.

    Outside it no difference step changes the energy, so the Hessian is
    the same on the crop (measured: whole-window Hessians cost 2-5x as much).
    """
    r0, r1, c0, c1 = kernels.region_box(np.ascontiguousarray(phi))
    if r1 <= r0:
        return 0, phi.shape[0], 0, phi.shape[1]
    extent = max(r1 - r0, c1 - c0)
    # forward differences reach x0 + 2 h_i and x0 + h_i + h_j
    margin = int(np.ceil(reach + 2.0 + basis.max_displacement(2.0 * np.asarray(std)[None], extent)))
    return max(r0 - margin, 0), min(r1 + margin, phi.shape[0]), max(c0 - margin, 0), min(c1 + margin, phi.shape[1])
