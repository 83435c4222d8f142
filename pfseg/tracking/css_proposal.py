"""Covariance scaled sampling for the particle tracker: the posterior's modes as the next step's proposal.

``tracker.proposal: css`` (docs/method.md): instead of the state-transition
prior, the next step draws from a Gaussian mixture over the basis state, one
component per heavy mode of this frame's particles, with the mode's
posterior covariance inflated by ``css_scale``; the weights are corrected
by p/q so the filter stays a valid importance sampler.  The mixture and its
densities are in :mod:`pfseg.smc.css`; this module measures the modes on
the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import energy
from ..smc.css import GaussianMixture, covariance_from_hessian, hessian
from .regions import mode_groups


@dataclass(frozen=True)
class CssSettings:
    """``tracker.css_*`` and the AR coefficient the modes' means are carried by."""

    scale: float  # css_scale: inflation of the posterior std
    max_spread: float  # css_max_spread: no direction's inflated std beyond this many noise std
    max_modes: int  # css_max_modes
    ar_coef: float


def posterior_mixture(frame, flow, edges, phis, v, W, std, scale, basis, reach, css: CssSettings, map_fn):
    """The heaviest modes of this frame's particles as a Gaussian mixture over the next basis state.

    Each mode's posterior covariance is the inverse of the cost's Hessian
    (energy / sigma_obs^2 of the mode's contour moved by a basis state,
    forward finite differences with the dynamics' noise ``std`` as steps)
    plus the dynamics' prior precision, its eigenvalues floored so that,
    inflated by ``css.scale``, no direction's std exceeds ``css.max_spread``
    noise std; the proposal's covariance is that carried one step by the
    dynamics (``a^2 Sigma_post + Sigma_s``).  ``map_fn(fn, items)`` maps
    over the tracker's workers.

    Returns
    -------
    (GaussianMixture, (m,) int ndarray of the particle each mode's contour is)
    """
    # inflated by css.scale, no direction may spread wider than css.max_spread noise std
    floor = (css.scale / (css.max_spread * float(std.max()))) ** 2
    window = (0, frame.shape[0], 0, frame.shape[1])
    groups = mode_groups(np.asarray(phis), W)[: css.max_modes]
    means, covs, masses, reps = [], [], [], []
    for rep, members in groups:

        def cost(points, rep=rep):
            def one(x):
                moved = basis.apply(phis[rep], x, reach)
                return energy(frame, moved, flow, edges=edges, window=window)["total"] / scale

            return np.array(map_fn(one, points))

        H = hessian(cost, np.zeros(basis.dim), std, scheme="forward")
        w = W[members]
        means.append(css.ar_coef * (w @ v[members]) / max(w.sum(), 1e-300))
        # the mode's posterior covariance (the cost's Hessian and the dynamics' prior together), carried
        # one step by the dynamics: a^2 Sigma_post + Sigma_s
        posterior = covariance_from_hessian(H + np.diag(1.0 / std**2), floor)
        covs.append(css.ar_coef**2 * posterior + np.diag(std**2))
        masses.append(max(w.sum(), 1e-300))
        reps.append(rep)
    mixture = GaussianMixture(np.array(means), np.array(covs), np.log(np.array(masses) / np.sum(masses)))
    return mixture, np.array(reps)
