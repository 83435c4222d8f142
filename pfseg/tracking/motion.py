"""How persistent the object's motion is, measured from the track itself.

The translation velocity follows ``v_t = a v_(t-1) + n_t``.  A fixed ``a``
below 1 lets a velocity die away in a few frames: harmless while the image
corrects every frame, but where an occluder hides the object the contour
stops while the object goes on.  How far a velocity carries is a property
of the sequence (a ventricle whose centre drifts smoothly from slice to
slice, an object that jitters in place), so it is measured from the
estimates' centroids over the frames where the outline was seen.

The regression of each one-frame velocity on the previous one is biased
towards 0 by the estimates' own jitter (consecutive differences share a
centroid, with opposite signs: at 2 px/frame and 0.3 px of jitter it reads
0.86 for a truly constant velocity).  Two-frame displacements
``D_t = c_t - c_(t-2)`` regressed on ``D_(t-2)`` carry four times the
signal for the same jitter, and their coefficient is ``a^2``.  It is shrunk
towards the configured ``ar_coef^2`` by a prior worth ``PRIOR_FRAMES``
frames of velocity noise.  Frames whose estimate was mostly hidden, or
whose area changed by more than ``MAX_AREA_CHANGE`` (a look-alike glued on
moves the centroid, not the object), start the chain of centroids again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

# the configured coefficient counts as this many frames of (translation-noise-sized) velocity
PRIOR_FRAMES = 5.0
# a frame whose estimate has more than this share of its outline hidden says nothing about the motion
MAX_HIDDEN = 0.5
# ... nor one whose area changed by more than this share since the last: its centroid moved because the region
# gained or lost a part (a look-alike glued on), not because the object moved
MAX_AREA_CHANGE = 0.15
# centroids kept: enough for D_t and D_(t-2)
HISTORY = 5
# displacement pairs kept for the innovation's size: the latest stretch of the track
MAX_PAIRS = 40
# the median of a chi-square with 2 degrees of freedom: median |r|^2 of a 2-D Gaussian residual over its
# per-component variance
CHI2_2_MEDIAN = 2.0 * np.log(2.0)


@dataclass(frozen=True)
class Persistence:
    """Sums of the regression of each two-frame displacement on the one before, and the recent centroids."""

    sxy: float = 0.0
    sxx: float = 0.0
    pairs: tuple = ()  # the latest (D_t, D_(t-2)) pairs, for the innovation's size
    centres: tuple = ()  # the latest centroids of seen estimates in a row, oldest first
    area: float = 0.0  # the last estimate's area

    def coefficient(self, prior, noise_px):
        """The measured AR coefficient in [0, 1], shrunk towards ``prior``."""
        k = PRIOR_FRAMES * (2.0 * float(noise_px)) ** 2
        if self.sxx + k <= 0:
            return float(prior)
        a2 = (self.sxy + k * float(prior) ** 2) / (self.sxx + k)
        return float(np.sqrt(np.clip(a2, 0.0, 1.0)))

    def innovation_std(self, a, prior_std):
        """Std (pixels per frame) of the velocity's innovation ``n_t``, measured; at most ``prior_std``.

        The residual of a two-frame displacement, ``D_t - a^2 D_(t-2)``,
        holds ``n_t + a n_(t-1)`` and the estimates' jitter, so its variance
        per component over ``1 + a^2`` bounds the innovation's from above.
        The variance is read from the median squared residual (a turn at
        the frame's edge is one large residual, not the typical one) and
        shrunk towards ``prior_std`` by the same ``PRIOR_FRAMES``.
        """
        if not self.pairs:
            return float(prior_std)
        a2 = float(a) ** 2
        now, before = (np.array([p[k] for p in self.pairs]) for k in (0, 1))
        squared = ((now - a2 * before) ** 2).sum(axis=1)
        var = float(np.median(squared)) / CHI2_2_MEDIAN / (1.0 + a2)  # per component
        n = len(self.pairs)
        var = (n * var + PRIOR_FRAMES * float(prior_std) ** 2) / (n + PRIOR_FRAMES)
        return float(min(float(prior_std), np.sqrt(var)))

    def updated(self, centre, hidden, area):
        """After an estimate with centroid ``centre`` (None when empty), ``hidden`` of its outline unseen."""
        jumped = self.area > 0 and abs(area / self.area - 1.0) > MAX_AREA_CHANGE
        if centre is None or hidden > MAX_HIDDEN or jumped:
            # the motion through a hidden stretch or a change of region is the prior's: the chain starts again
            return replace(self, centres=() if centre is None else (np.asarray(centre, dtype=float),), area=float(area))
        centres = (*self.centres, np.asarray(centre, dtype=float))[-HISTORY:]
        if len(centres) < HISTORY:
            return replace(self, centres=centres, area=float(area))
        now = centres[-1] - centres[-3]
        before = centres[-3] - centres[-5]
        return Persistence(
            self.sxy + float(now @ before),
            self.sxx + float(before @ before),
            (*self.pairs, (now, before))[-MAX_PAIRS:],
            centres,
            float(area),
        )
