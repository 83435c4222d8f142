"""The contour transition density of docs/method.md (section 4), from the stored particle history.

``p(X_{t+1} | X_t)`` for X = (contour C, effective-basis state v):

    log p = log N(v_{t+1}; a v_t, diag(std^2)) - d^2(C_{t+1}, T_{v_{t+1}} C_t) / sigma_obs^2

the Gauss-Markov velocity in the effective basis times the residual term:
``T_v C_t`` is the source contour moved by the target's state (its normal
displacement at arclength-spaced basis points, or its affine map, and its
translation) and ``d^2`` the area between it and the target contour, in
the pixel units the filter's weights use (``sigma_obs^2`` is the run's
likelihood scale).  The area is approximated from the polygons (the
integral of the distance to the target along the moved contour, plus the
difference of the two areas), so the N x N matrix of a frame pair costs
one compiled pass over N^2 contours of points, not N^2 level-set moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import kernels
from ..smc.history import FrameParticles
from ..tracking.dynamics import GaussMarkovModel
from .kernels import predicted_residuals

# distances to a target contour beyond this many pixels all count the same: a contour that far off along
# its length costs d^2 / sigma_obs^2 of order 10 or more, a weight of ~0 anyway
DISTANCE_CAP = 6.0


@dataclass(frozen=True)
class PreparedContour:
    """One particle's contour as the transition density reads it (P vertices over all its polygons)."""

    points: np.ndarray  # (P, 2)
    normals: np.ndarray  # (P, 2) outward, unit length
    s: np.ndarray  # (P,) arclength parameter in [0, 1)
    ds: np.ndarray  # (P,) arclength weight of each vertex
    following: np.ndarray  # (P,) index of each vertex's successor in its polygon
    area: float  # the region's area (shoelace)
    centre: np.ndarray  # (2,) the region's centroid


def prepared_contour(polygons) -> PreparedContour:
    """One particle's polygons ordered as :class:`~pfseg.tracking.bases.DeformBasis` parametrises them.

    Components longest first, each from its top-most (then left-most)
    vertex; the arclength parameter runs over their concatenated length,
    normalised to [0, 1).  The polygons must have the region on their left
    (as :func:`pfseg.levelset.extract_contours` gives them).

    Returns
    -------
    PreparedContour
    """
    comps = [np.asarray(p, dtype=float) for p in polygons if len(p) >= 3]
    if not comps:
        empty = np.empty((0, 2))
        return PreparedContour(empty, empty, np.empty(0), np.empty(0), np.empty(0, np.int64), 0.0, np.zeros(2))
    lengths = [np.hypot(*(np.roll(c, -1, axis=0) - c).T).sum() for c in comps]
    comps = [comps[k] for k in np.argsort(-np.asarray(lengths), kind="stable")]
    pts, nrm, s, ds, nxt = [], [], [], [], []
    start, count = 0.0, 0
    for c in comps:
        top = int(np.lexsort((c[:, 1], c[:, 0]))[0])
        c = np.roll(c, -top, axis=0)
        step = np.roll(c, -1, axis=0) - c
        seg = np.hypot(*step.T)
        # the outward normal of a polygon with the region on its left is the right of travel: (dc, -dr)
        seg_n = np.stack([step[:, 1], -step[:, 0]], axis=1) / np.maximum(seg, 1e-12)[:, None]
        vertex_n = seg_n + np.roll(seg_n, 1, axis=0)
        vertex_n /= np.maximum(np.hypot(*vertex_n.T), 1e-12)[:, None]
        cum = start + np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        pts.append(c)
        nrm.append(vertex_n)
        s.append(cum)
        ds.append(0.5 * (seg + np.roll(seg, 1)))
        nxt.append(count + (np.arange(len(c)) + 1) % len(c))
        start += seg.sum()
        count += len(c)
    points = np.vstack(pts)
    following = np.concatenate(nxt).astype(np.int64)
    area_terms = points[:, 0] * points[following, 1] - points[following, 0] * points[:, 1]
    area = 0.5 * area_terms.sum()
    centre = points.mean(axis=0)
    if abs(area) > 1e-9:  # the polygon centroid, holes included
        cr = ((points[:, 0] + points[following, 0]) * area_terms).sum() / (6 * area)
        cc = ((points[:, 1] + points[following, 1]) * area_terms).sum() / (6 * area)
        centre = np.array([cr, cc])
    return PreparedContour(
        np.ascontiguousarray(points),
        np.ascontiguousarray(np.vstack(nrm)),
        np.concatenate(s) / max(start, 1e-12),
        np.concatenate(ds),
        following,
        float(area),
        centre,
    )


class FrameContours:
    """Contours of one frame (every stored particle, or any list of them), prepared once for the transition density.

    Build it from a stored frame (``FrameContours(frame)``) or from each
    contour's polygons and basis state (:meth:`of`).
    """

    def __init__(self, frame: FrameParticles):
        n = len(frame.offsets) - 1
        self._prepare(int(frame.index), [frame.polygons(i) for i in range(n)], frame.states, frame.log_weights)

    @classmethod
    def of(cls, index: int, polygons: list, states, log_weights=None, prepared=None) -> FrameContours:
        """Contours of frame ``index``: ``polygons[i]`` is contour i's list of (P, 2) polygons, ``states`` (n, d).

        ``prepared`` may hold each contour's :func:`prepared_contour`, made once by the caller.
        """
        self = cls.__new__(cls)
        states = np.atleast_2d(np.asarray(states, dtype=float))
        if len(states) != len(polygons):
            raise ValueError(f"expected one state per contour, got {len(states)} states for {len(polygons)} contours")
        lw = np.zeros(len(polygons)) if log_weights is None else log_weights
        self._prepare(int(index), list(polygons), states, lw, prepared)
        return self

    def _prepare(self, index, polygons, states, log_weights, prepared=None):
        n = len(polygons)
        self.polygons = polygons
        prepared = [prepared_contour(p) for p in self.polygons] if prepared is None else list(prepared)
        self.prepared = prepared
        self.n = n
        self.points = np.vstack([p.points for p in prepared])
        self.normals = np.vstack([p.normals for p in prepared])
        self.s = np.concatenate([p.s for p in prepared])
        self.ds = np.concatenate([p.ds for p in prepared])
        sizes = np.array([len(p.points) for p in prepared])
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.following = np.concatenate([p.following + o for p, o in zip(prepared, self.offsets[:-1])]).astype(np.int64)
        self.areas = np.array([p.area for p in prepared])
        self.centres = np.array([p.centre for p in prepared])
        self.index = index
        self.states = np.asarray(states, dtype=float)
        self.log_weights = np.asarray(log_weights, dtype=float)

    def distance_maps(self, margin):
        """Unsigned distance to each particle's contour, capped, on one window around all of them.

        Returns (maps (N, H, W), origin (row, column)); kept for the last ``margin`` asked for.
        """
        cached = getattr(self, "_maps", None)
        if cached is not None and cached[0] == margin:
            return cached[1]
        out = self._distance_maps(margin)
        self._maps = (margin, out)
        return out

    def _distance_maps(self, margin):
        if len(self.points) == 0:
            return np.full((self.n, 1, 1), DISTANCE_CAP), np.zeros(2)
        lo = np.floor(self.points.min(axis=0) - margin)
        hi = np.ceil(self.points.max(axis=0) + margin)
        shape = (hi - lo + 1).astype(int)
        maps = np.empty((self.n, *shape))
        for i in range(self.n):
            a, b = self.offsets[i], self.offsets[i + 1]
            if a == b:
                maps[i] = DISTANCE_CAP
                continue
            p = self.points[a:b] - lo
            segments = np.ascontiguousarray(np.hstack([p, p[self.following[a:b] - a]]))
            maps[i] = kernels.band_distance(segments, int(shape[0]), int(shape[1]), DISTANCE_CAP)
        return maps, lo


def transition_matrix(source: FrameContours, target: FrameContours, model: GaussMarkovModel, key: int):
    """(N_source, N_target) matrix of ``log p(x_target^j | x_source^i)`` for one step of a run from ``key``."""
    # the Gauss-Markov velocity term, with the dynamics the filter used for this step
    log_velocity = model.step(target.index, key).log_density(target.states, source.states)
    # the residual term
    maps, origin = target.distance_maps(DISTANCE_CAP + max(float(np.abs(target.states).max(initial=0.0)), 1.0))
    moves = model.basis.contour_moves(target.states)
    d2 = predicted_residuals(
        source.points,
        source.normals,
        source.s,
        source.ds,
        source.following,
        source.offsets,
        np.ascontiguousarray(source.centres, dtype=float),
        moves.kind,
        moves.translations,
        moves.y,
        moves.second,
        moves.freq,
        moves.a,
        moves.b,
        moves.linear,
        maps,
        float(origin[0]),
        float(origin[1]),
        np.ascontiguousarray(target.areas),
    )
    return log_velocity - d2 / model.runs[int(key)].scale
