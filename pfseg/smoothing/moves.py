"""Metropolis-Hastings moves of smoothed contours: new support where the filter had none (docs/method.md, 4).

Backward simulation picks among the filter's particles; where all of them
glued on a blob, cut a hole or shrank on an outlier frame, the smoothed
draw is the least wrong of them.  After it, every trajectory's contour at
frame t may be replaced (:func:`pfseg.smc.rejuvenation.rejuvenate`) by one
proposed from its smoothed neighbours at t-1 and t+1:

- the basis state ``v'`` from the dynamics' conditional given both
  neighbours: ``N(v; a_t v_{t-1}, s_t^2) N(v_{t+1}; a_{t+1} v, s_{t+1}^2)``,
  a Gaussian (per component);
- the contour, with probability 1/2 each:
  - *carried*: the neighbour at t-1 moved by ``v'``, then mode-tracked on
    frame t as the filter mode-tracks (pulled towards that start and the
    key shape carried to its pose): a fit to frame t from where the
    dynamics lead;
  - *between*: the contour halfway between the two neighbours (their
    signed distances averaged with their centroids aligned, placed at the
    centroids' midpoint), not mode-tracked: on an outlier frame (a blob
    glued on, a hole, a noise burst) mode tracking pulls it back to what
    the frame wrongly shows (measured on development sequences of the
    outlier kind: 0.960 mode-tracked against 0.980 not, Dice on the
    outlier frames), and the target's image term still weighs it.

The target is the full conditional ``g_t(C) f_t(x | x_{t-1}) f_{t+1}(x_{t+1} | x)``:
the image energy and the shape memory of frame t as the filter weighed them
(:class:`~pfseg.smoothing.frame_terms.ImageTerms`) and the contour
transition density (:mod:`.transition`) into and out of the frame.  Not
part of it: the filter's pull towards the last estimate (a weak-evidence
term) and its refit of the key shape to what an occluder leaves seen.

The proposal density counts the sampled basis state only: a contour made
from it (mode-tracked, or halfway between the neighbours, which does not
depend on it) is taken as the deterministic map PF-MT takes mode tracking
for, the approximation the filter's own weights make (the residual is
charged in the transition density).  So on contours the moves are not
exact; the sampler itself is, on a model where the proposal's density is
the state's: the linear-Gaussian test of :mod:`pfseg.smc.rejuvenation`.
And the target is not quite the one backward simulation drew for (the
filter's weights): the moves draw towards this one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..levelset import band_sdf_from_polygons, reinitialise
from ..smc.gaussian import log_diagonal_normal
from ..tracking.dynamics import MIN_STD, GaussMarkovModel
from ..tracking.moved import drop_unsupported
from ..tracking.particle_work import ModeTracking, pulled_evolution
from ..tracking.region_measures import particle_polygons
from ..tracking.window import Window
from .frame_terms import ImageTerms
from .transition import FrameContours, PreparedContour, prepared_contour, transition_matrix

# the two ways a contour is proposed, each half the time: carried by the dynamics, or between the neighbours
CARRY_SHARE = 0.5
# a candidate's cost is measured on its box grown by this share of its extent (room for its carried key shape)
COST_MARGIN = 0.25


@dataclass
class Candidate:
    """One contour of a smoothed trajectory: its polygons (frame coordinates) and basis state (d,)."""

    polygons: list
    v: np.ndarray
    made: str = "filter"  # "filter" (a forward particle), "carried" or "between" (a move's proposal)
    energy: float | None = None  # the image and shape cost at its own frame, once measured
    _points: np.ndarray | None = field(default=None, repr=False)
    _prepared: PreparedContour | None = field(default=None, repr=False)
    _alone: FrameContours | None = field(default=None, repr=False)

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = np.vstack(self.polygons) if self.polygons else np.empty((0, 2))
        return self._points

    @property
    def prepared(self) -> PreparedContour:
        if self._prepared is None:
            self._prepared = prepared_contour(self.polygons)
        return self._prepared

    def alone(self, index) -> FrameContours:
        """This contour by itself, prepared for the transition density (made once: a neighbour of many moves)."""
        if self._alone is None:
            self._alone = contours_of(index, [self])
        return self._alone


def contours_of(index, candidates) -> FrameContours:
    """Candidates of frame ``index`` prepared for the transition density."""
    return FrameContours.of(
        index, [c.polygons for c in candidates], [c.v for c in candidates], prepared=[c.prepared for c in candidates]
    )


def filter_candidates(contours: FrameContours) -> list:
    """The forward particles of a frame as candidates."""
    return [
        Candidate(contours.polygons[i], contours.states[i], _prepared=contours.prepared[i]) for i in range(contours.n)
    ]


def _box(candidates, margin, shape):
    """(r0, r1, c0, c1): the window around every candidate's points grown by ``margin``, inside the frame."""
    pts = [c.points for c in candidates if len(c.points)]
    if not pts:
        return 0, shape[0], 0, shape[1]
    allpts = np.vstack(pts)
    lo = np.maximum(np.floor(allpts.min(axis=0) - margin), 0).astype(int)
    hi = np.minimum(np.ceil(allpts.max(axis=0) + margin + 1), shape).astype(int)
    return int(lo[0]), int(hi[0]), int(lo[1]), int(hi[1])


def _sdf(candidate, box, width):
    r0, r1, c0, c1 = box
    return band_sdf_from_polygons(candidate.polygons, (r1 - r0, c1 - c0), width, origin=(r0, c0))


def _halfway(previous, following, box, reach, full):
    """The contour halfway between two: their shapes averaged with centroids aligned, at the centroids' midpoint.

    Averaging the two signed distances where they lie shrinks the result
    across the motion (two equal discs d apart average to an ellipse whose
    minor semi-axis is sqrt(r^2 - d^2 / 4)); aligned first, equal shapes
    average to themselves.
    """
    half = 0.5 * (following.prepared.centre - previous.prepared.centre)
    a = Candidate([p + half for p in previous.polygons], previous.v)
    b = Candidate([p - half for p in following.polygons], following.v)
    # aligned, they differ by their change of shape only: exact distances out to their boxes' gap suffice
    width = min(full, reach + _gap(a.points, b.points) + 2.0)
    return reinitialise(0.5 * (_sdf(a, box, width) + _sdf(b, box, width)), reach)


def _halfway_tracking(mt: ModeTracking, pull: float) -> ModeTracking | None:
    """The mode tracking of halfway contours: pulled ``pull`` times the filter's towards the start; None if 0.

    Only the pull towards the start is scaled; the shape memory keeps the
    filter's weight (``pulled_evolution`` pulls with ``1 / residual_var``
    towards the start and ``shape_weight / residual_var`` towards the shape).
    """
    if pull <= 0:
        return None
    return replace(mt, residual_var=mt.residual_var / pull, shape_weight=mt.shape_weight / pull)


def _extent(points) -> float:
    """The larger side of the points' bounding box (pixels); 0 for none."""
    return float(np.ptp(points, axis=0).max()) if len(points) else 0.0


def _gap(p, q):
    """The largest difference between the bounding boxes of two point sets (pixels); 0 if either is empty."""
    if not len(p) or not len(q):
        return 0.0
    return float(np.abs(np.r_[p.min(axis=0) - q.min(axis=0), p.max(axis=0) - q.max(axis=0)]).max())


class ContourProposal:
    """``q_t(. | x_{t-1}, x_{t+1})``: a basis state from the dynamics' conditional, a contour carried or between."""

    def __init__(self, kernel: ContourMoveKernel, t, previous, following):
        self.kernel, self.t, self.previous, self.following = kernel, t, previous, following
        model, run, key = kernel.model, kernel.run, kernel.key
        into = model.step(run[t], key)
        s_in = np.maximum(into.std, MIN_STD)
        mean, precision = into.a * previous.v, 1.0 / s_in**2
        if following is not None:
            out = model.step(run[t + 1], key)
            s_out = np.maximum(out.std, MIN_STD)
            # the product of the two Gaussians in v: N(v; a_t v_prev, s_t^2) N(v_next; a_{t+1} v, s_{t+1}^2)
            precision = precision + out.a**2 / s_out**2
            mean = (into.a * previous.v / s_in**2 + out.a * following.v / s_out**2) / precision
        self.mean, self.std = mean, 1.0 / np.sqrt(precision)

    def sample(self, rng):
        v = self.mean + self.std * rng.normal(size=self.mean.shape)
        # halfway needs two regions; from an empty neighbour the contour is carried (or stays empty)
        both = self.following is not None and len(self.previous.points) and len(self.following.points)
        between = bool(both) and rng.uniform() >= CARRY_SHARE
        return self.kernel.proposed(self.t, self.previous, self.following, v, between)

    def log_density(self, states):
        return log_diagonal_normal(np.array([s.v for s in states]), self.mean, self.std)


class ContourMoveKernel:
    """The moves of one run of a track (:class:`pfseg.smc.rejuvenation.MoveKernel`).

    Parameters
    ----------
    run : list of int
        The run's frame indices, the key frame first (position 0 is never moved).
    model : GaussMarkovModel
        The track's state model.
    terms : ImageTerms
        Every frame's image terms.
    mt : ModeTracking
        The filter's mode-tracking numbers.
    speck_area : float
        Islands and holes below this are noise.
    shape : (int, int)
        The frame's shape.
    """

    def __init__(
        self, run, model: GaussMarkovModel, terms: ImageTerms, mt: ModeTracking, speck_area, shape, halfway_pull=0.0
    ):
        self.run, self.key = list(run), int(run[0])
        self.model, self.terms, self.mt, self.speck_area, self.shape = model, terms, mt, speck_area, shape
        self.halfway = _halfway_tracking(mt, halfway_pull)
        self.scale = model.runs[self.key].scale
        terms.rotations_along(self.run)  # which half turn the key shape is carried at, frame by frame

    def proposal(self, t, previous, following):
        return ContourProposal(self, t, previous, following)

    def proposed(self, t, previous, following, v, between) -> Candidate:
        """The contour of a proposed state ``v``: carried from ``previous`` and mode-tracked, or between the neighbours."""
        mt, basis = self.mt, self.model.basis
        around = [previous] if following is None else [previous, following]
        extent = max(_extent(c.points) for c in around)
        evolved = 2.0 * mt.iterations * mt.dt if mt.enabled else 0.0
        margin = mt.reach + basis.max_displacement(v[None], extent) + evolved + 2.0
        box = _box(around, margin, self.shape)
        full = float(np.hypot(box[1] - box[0], box[3] - box[2])) + 1.0
        if between:
            start = _halfway(previous, following, box, mt.reach, full)
        else:
            start = basis.apply(_sdf(previous, box, mt.reach), v, mt.reach)
        phi = start
        tracking = self.halfway if between else mt
        if tracking is not None and tracking.enabled and tracking.iterations > 0:
            phi = self._mode_tracked(t, start, box, tracking)
        made = "between" if between else "carried"
        return Candidate(particle_polygons(phi, np.array([box[0], box[2]], dtype=float)), np.asarray(v), made)

    def _mode_tracked(self, t, start, box, mt):
        """Mode tracking ``mt`` of ``start`` (on ``box``) on frame t: towards the data, ``start`` and the key shape."""
        full = self.terms.frame(self.run[t], self.run[t - 1], self.key)
        terms = full.on(box)
        shape_phi = start
        if full.shape is not None and mt.shape_weight > 0:
            carried, _ = full.shape.carried(start, full.rotation, Window(*box))
            shape_phi = start if carried is None else carried
        phi = pulled_evolution(mt, start, shape_phi, terms.image, terms.flow, terms.edges, terms.hold, self.speck_area)
        return drop_unsupported(phi, start, mt.reach)

    def log_target(self, t, states, previous, following):
        index = self.run[t]
        terms = None
        for s in states:
            if s.energy is None:  # on a box around it, measured so that every candidate of the frame compares
                terms = self.terms.frame(index, self.run[t - 1], self.key) if terms is None else terms
                extent = _extent(s.points)
                box = _box([s], self.mt.reach + 2.0 + COST_MARGIN * extent, self.shape)
                s.energy = terms.cost(_sdf(s, box, self.mt.reach), box)
        energies = np.array([s.energy for s in states])
        here = contours_of(index, states)
        into = transition_matrix(previous.alone(self.run[t - 1]), here, self.model, self.key)[0]
        log_p = -energies / self.scale + into
        if following is not None:
            log_p = log_p + transition_matrix(here, following.alone(self.run[t + 1]), self.model, self.key)[:, 0]
        return log_p
