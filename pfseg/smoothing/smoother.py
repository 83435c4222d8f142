"""Offline smoothing of a particle track: backward simulation along every run of the schedule.

A track is a set of runs, each a chain of frames from a key frame (the
given outline) forwards or backwards.  Along each chain the forward
particles, their filtering weights and the contour transition density
(:mod:`.transition`) give R smoothed trajectories by backward simulation
(:data:`pfseg.smc.BACKWARD`).  Per frame the smoothed estimate is the mean
signed distance of the R drawn particles thresholded at zero, and the
fraction of draws covering a pixel is its smoothed probability.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..levelset import area_preserving, band_sdf_from_polygons
from ..smc import BACKWARD, ParticleHistory
from ..smc.rejuvenation import MoveStats, rejuvenate
from ..tracking.dynamics import GaussMarkovModel
from ..tracking.particle_work import ModeTracking
from .frame_terms import ImageTerms
from .moves import ContourMoveKernel, filter_candidates
from .transition import FrameContours, transition_matrix


@dataclass
class SmoothResult:
    """Smoothed masks (T, M, N) bool, probabilities (T, M, N) uint8, per frame what the draws held, the moves' stats."""

    masks: np.ndarray
    probability: np.ndarray
    frames: list
    moves: MoveStats | None = None


@dataclass(frozen=True)
class Moves:
    """What the Metropolis-Hastings moves after backward simulation need (:mod:`.moves`).

    ``sweeps`` passes over every run; ``terms`` the frames' image terms;
    ``mt`` the filter's mode tracking; ``speck_area`` per key frame;
    ``halfway_pull`` how much harder than the filter's a halfway contour's
    mode tracking pulls towards it (0: not mode-tracked).
    """

    sweeps: int
    terms: ImageTerms
    mt: ModeTracking
    speck_area: dict
    halfway_pull: float = 0.0


def chains(history: ParticleHistory) -> list:
    """The runs of a track: lists of frame indices, each from a key frame along its source links."""
    children: dict[int, list[int]] = {}
    for f in history.frames.values():
        if f.source is not None:
            children.setdefault(f.source, []).append(f.index)
    runs = []
    for key in sorted(t for t, f in history.frames.items() if f.source is None):
        for first in sorted(children.get(key, [])):
            run = [key, first]
            while len(children.get(run[-1], [])) == 1:
                run.append(children[run[-1]][0])
            runs.append(run)
        if key not in children:
            runs.append([key])
    return runs


class _ChainModel:
    """``log_transition(t, j)`` along one chain: the frame pair's whole matrix, computed once per step."""

    def __init__(self, contours, model, key):
        self.contours, self.model, self.key = contours, model, key
        self._step, self._matrix = None, None

    def __call__(self, t, j):
        if self._step != t:
            self._step = t
            self._matrix = transition_matrix(self.contours[t], self.contours[t + 1], self.model, self.key)
        return self._matrix[:, j]


def smoothed_estimate(polygons_of, draws, shape, reach):
    """Mean signed distance of the drawn particles at their median area, and the fraction of draws covering each pixel.

    ``polygons_of(i)`` gives particle i's polygons (frame coordinates);
    ``draws`` (R,) the drawn particle indices.  Work is done on the window
    around the drawn contours.
    """
    ids, counts = np.unique(draws, return_counts=True)
    polys = {int(i): polygons_of(int(i)) for i in ids}
    points = [p for i in ids for p in polys[int(i)]]
    mask = np.zeros(shape, dtype=bool)
    probability = np.zeros(shape)
    if not points:
        return mask, probability.astype(np.uint8)
    allpts = np.vstack(points)
    lo = np.maximum(np.floor(allpts.min(axis=0) - reach - 1), 0).astype(int)
    hi = np.minimum(np.ceil(allpts.max(axis=0) + reach + 2), shape).astype(int)
    window = tuple(hi - lo)
    mean = np.zeros(window)
    prob = np.zeros(window)
    areas = []
    for i, c in zip(ids, counts):
        sdf = band_sdf_from_polygons(polys[int(i)], window, reach, origin=lo)
        inside = sdf < 0
        mean += c * sdf
        prob += c * inside
        areas.append(int(inside.sum()))
    R = counts.sum()
    # as the filter's estimate: the mean's shape at the draws' median area (a plain mean erodes where they differ)
    mask[lo[0] : hi[0], lo[1] : hi[1]] = area_preserving(mean / R, float(np.median(np.repeat(areas, counts)))) < 0
    probability[lo[0] : hi[0], lo[1] : hi[1]] = prob / R
    return mask, np.clip(np.round(probability * 255), 0, 255).astype(np.uint8)


def smooth_history(
    history: ParticleHistory, shape, key_masks: dict, trajectories=100, method="ffbsi", rng=None, moves=None,
    n_frames=None,
) -> SmoothResult:  # fmt: skip
    """R smoothed trajectories along every run of a track, and the smoothed masks they give.

    Parameters
    ----------
    history : ParticleHistory
        What :class:`~pfseg.tracking.particle.ParticleTracker` stored, with its ``model``.
    shape : (int, int)
        Frame shape.
    key_masks : dict
        Key frame index -> the given outline (kept as it is: it is not estimated).
    trajectories : int
        R, the number of backward trajectories per run.
    method : str
        One of :data:`pfseg.smc.BACKWARD`.
    rng : numpy.random.Generator
    moves : Moves, optional
        Metropolis-Hastings moves of the drawn trajectories after backward
        simulation (:mod:`.moves`); None or 0 sweeps: none.
    n_frames : int, optional
        The track's frames (default: up to the history's last): frames with no particles stay empty.

    Returns
    -------
    SmoothResult
    """
    if method not in BACKWARD:
        raise ValueError(f"method must be one of {list(BACKWARD)}, got {method!r}")
    if trajectories < 1:
        raise ValueError(f"trajectories must be >= 1, got {trajectories}")
    model = GaussMarkovModel.from_dict(history.model)
    rng = np.random.default_rng() if rng is None else rng
    T = max(history.frames) + 1 if n_frames is None else int(n_frames)
    masks = np.zeros((T, *shape), dtype=bool)
    probability = np.zeros((T, *shape), dtype=np.uint8)
    report: list[dict | None] = [None] * T
    stats = MoveStats() if moves is not None and moves.sweeps > 0 else None
    for run in chains(history):
        key = run[0]
        masks[key] = key_masks[key]
        probability[key] = np.where(key_masks[key], 255, 0)
        report[key] = {"index": key, "key": True, "distinct": 1}
        if len(run) == 1:
            continue
        contours = [FrameContours(history.frames[t]) for t in run]
        log_weights = [c.log_weights for c in contours]
        ancestors = [None] + [np.asarray(history.frames[t].ancestors) for t in run[1:]]
        paths = BACKWARD[method](
            log_weights,
            _ChainModel(contours, model, key),
            trajectories,
            rng,
            log_bound=lambda t, key=key: model.log_bound(key),
            ancestors=ancestors,
        )
        pools = [filter_candidates(c) for c in contours]
        if stats is not None:
            kernel = ContourMoveKernel(
                run, model, moves.terms, moves.mt, moves.speck_area[key], shape, moves.halfway_pull
            )
            paths, run_stats = rejuvenate(paths, pools, kernel, rng, moves.sweeps, fixed=[0])
            stats.proposals += run_stats.proposals
            stats.tried += run_stats.tried
            stats.accepted += run_stats.accepted
        for step, t in enumerate(run[1:], start=1):
            draws = paths[step]
            pool = pools[step]
            masks[t], probability[t] = smoothed_estimate(lambda i, p=pool: p[i].polygons, draws, shape, model.reach)
            report[t] = {"index": t, "key": False, "distinct": int(len(np.unique(draws)))}
            if stats is not None:
                report[t]["moved"] = int(sum(pool[i].made != "filter" for i in draws))
    return SmoothResult(masks=masks, probability=probability, frames=report, moves=stats)
