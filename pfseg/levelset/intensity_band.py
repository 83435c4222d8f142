"""An implied outline's boundary moved by the intensities the key outlines show on either side of theirs.

A shape interpolated between key outlines is right to a pixel or two near
the keys and further off between them.  The keys also say what the
structure's boundary looks like in this scan: the intensities just inside
their outlines and just outside.  Within ``BAND`` pixels of an implied
outline, a pixel is inside when

    s(x) < gain * L(I(x)),

``s`` the implied shape's signed distance (negative inside) and ``L`` the log
ratio of the two intensity histograms (inside over outside, from the keys'
pixels within ``BAND`` of their outlines): a pixel that looks like the
structure pulls the boundary out by ``gain`` pixels per unit of evidence,
one that looks like its surroundings pulls it in.  ``gain`` is how far the
image is trusted; the caller measures it on the keys (:func:`best_gain`).

Measured on the 20 real cases of ``benchmarks/interp.py`` (keys every 5th /
10th / 20th slice, the shape with its implied area): the best single gain
for all cases gives 0.924 / 0.887 / 0.788 against 0.914 / 0.867 / 0.751 for
the shape alone, the best gain per case 0.928 / 0.894 / 0.800.  It is 0 for
most grey nuclei (their boundary in a T1 is too faint) and 2-8 for the
ventricles and the whole brain; the grid ends at 4 (see ``GAIN_GRID``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..metrics import dice
from .sdf import sdf_from_mask

BAND = 3.0  # pixels each side of an outline: where the intensities are sampled and the boundary may move
BINS = 24
RANGE_PERCENTILES = (1.0, 99.0)  # the histograms' range: the band's intensities without their extreme 1 %
# pixels per unit of log ratio; below 0.25 nothing moves, and 8 (tried) won on one or two keys' noise
GAIN_GRID = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
GAIN_TOLERANCE = 0.005  # the lowest gain within this Dice of the best is taken: no image unless it earns it


@dataclass(frozen=True)
class IntensityRatio:
    """The log ratio of the inside and outside intensity histograms near the key outlines."""

    edges: np.ndarray  # (BINS + 1,)
    log_ratio: np.ndarray  # (BINS,)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """The log ratio (M, N) at every pixel of ``image`` (M, N); intensities beyond the range take the end bins."""
        bins = np.clip(np.digitize(image, self.edges) - 1, 0, len(self.log_ratio) - 1)
        return self.log_ratio[bins]


def band_samples(frame: np.ndarray, mask: np.ndarray) -> tuple:
    """(inside, outside): the intensities of ``frame`` (M, N) within ``BAND`` of the outline ``mask`` (M, N)."""
    s = sdf_from_mask(mask)
    near, image = np.abs(s) <= BAND, np.asarray(frame, float)
    return image[near & (s < 0)], image[near & (s >= 0)]


def ratio_of(samples: list) -> IntensityRatio:
    """The :class:`IntensityRatio` of a list of :func:`band_samples`.

    Each histogram gets one count per bin added (a Laplace prior), so an intensity seen on one side only
    has a large but finite ratio.
    """
    a = np.concatenate([inside for inside, _ in samples])
    b = np.concatenate([outside for _, outside in samples])
    lo, hi = np.percentile(np.concatenate([a, b]), RANGE_PERCENTILES)
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, BINS + 1)
    h_in = np.histogram(np.clip(a, edges[0], edges[-1]), edges)[0] + 1.0
    h_out = np.histogram(np.clip(b, edges[0], edges[-1]), edges)[0] + 1.0
    return IntensityRatio(edges, np.log(h_in / h_in.sum()) - np.log(h_out / h_out.sum()))


def intensity_ratio(frames, keys: dict) -> IntensityRatio:
    """The :class:`IntensityRatio` of the pixels within ``BAND`` of the outlines ``keys`` {frame: (M, N) bool}."""
    return ratio_of([band_samples(frames[t], mask) for t, mask in keys.items()])


def refined(sdf: np.ndarray, log_ratio: np.ndarray, gain: float) -> np.ndarray:
    """The mask (M, N) of the outline ``sdf < 0`` with its boundary moved by the evidence ``log_ratio`` (M, N).

    ``sdf`` need not be a true distance: the distance is recomputed from its inside.
    """
    inside = sdf < 0
    if gain <= 0 or not inside.any():
        return inside
    s = sdf_from_mask(inside)
    return np.where(np.abs(s) <= BAND, s < gain * log_ratio, inside)


@dataclass(frozen=True)
class GainTrial:
    """One key outline predicted without itself, with the evidence of its frame and the gain's scale there."""

    sdf: np.ndarray  # (M, N) the predicted shape
    log_ratio: np.ndarray  # (M, N) the frame's evidence, from the other keys
    truth: np.ndarray  # (M, N) bool, the key's outline
    scale: float = 1.0  # the gain is multiplied by this on this prediction


def best_gain(trials: list) -> tuple:
    """(gain, {gain: mean Dice}) over ``GAIN_GRID``: the lowest gain within ``GAIN_TOLERANCE`` of the best; 0 with no trials."""
    if not trials:
        return 0.0, {}
    scores = {
        g: float(np.mean([dice(refined(p.sdf, p.log_ratio, g * p.scale), p.truth) for p in trials])) for g in GAIN_GRID
    }
    top = max(scores.values())
    return next(g for g in GAIN_GRID if scores[g] >= top - GAIN_TOLERANCE), scores
