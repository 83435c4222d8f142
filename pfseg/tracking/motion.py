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

from dataclasses import dataclass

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


@dataclass(frozen=True)
class Persistence:
    """Sums of the regression of each two-frame displacement on the one before, and the recent centroids."""

    sxy: float = 0.0
    sxx: float = 0.0
    centres: tuple = ()  # the latest centroids of seen estimates in a row, oldest first
    area: float = 0.0    # the last estimate's area

    def coefficient(self, prior, noise_px):
        """The measured AR coefficient in [0, 1], shrunk towards ``prior``."""
        k = PRIOR_FRAMES * (2.0 * float(noise_px)) ** 2
        if self.sxx + k <= 0:
            return float(prior)
        a2 = (self.sxy + k * float(prior) ** 2) / (self.sxx + k)
        return float(np.sqrt(np.clip(a2, 0.0, 1.0)))

    def updated(self, centre, hidden, area):
        """After an estimate with centroid ``centre`` (None when empty), ``hidden`` of its outline unseen."""
        jumped = self.area > 0 and abs(area / self.area - 1.0) > MAX_AREA_CHANGE
        if centre is None or hidden > MAX_HIDDEN or jumped:
            # the motion through a hidden stretch or a change of region is the prior's: the chain starts again
            return Persistence(self.sxy, self.sxx, () if centre is None else (np.asarray(centre, dtype=float),),
                               float(area))
        centres = (*self.centres, np.asarray(centre, dtype=float))[-HISTORY:]
        sxy, sxx = self.sxy, self.sxx
        if len(centres) == HISTORY:
            now = centres[-1] - centres[-3]
            before = centres[-3] - centres[-5]
            sxy += float(now @ before)
            sxx += float(before @ before)
        return Persistence(sxy, sxx, centres, float(area))
