"""Finding the object again where it comes out from behind an occluder.

While an occluder hides the object, every particle inside the held pixels
costs the same, and only the particles that stick out where the image shows
background are charged: the cloud's velocity is shaped by negative evidence
alone.  Over a long occlusion it lags or spreads along the occluder, and 64
particles no longer cover the place where the object comes out (on the
development seeds of the robust benchmark the occluder kind lost 23 frames
of one sequence this way, the estimate left behind in the bar).

So when most of the last estimate's outline was hidden in the last frame and
is in this one (a single hidden frame is more often an outlier frame, where a
search finds look-alike noise), the seen part of the frame is searched for
the object: the last estimate's region is correlated
with the region energy's per-pixel gain (:func:`~pfseg.levelset.energy.region_gain`,
0 on held pixels), which gives, for every shift, how much lower the region
energy of the shifted region is than with no region there.  Where the best
shift gains at least ``MIN_GAIN_SHARE`` of the region's area, a share of the
particles is proposed there: their translation takes them to it, the rest
of their state comes from the dynamics.  They then compete with the others
on the same cost; no proposal weight corrects them, since the dynamics'
density is what the hidden stretch made unreliable.

The tracker runs the same search after a slip (an estimate that shrank
suddenly and lost the key's shape: a fast object that turned where the
dynamics did not foresee it).

Knows nothing of configs or random generators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# search when more than this share of the last estimate's outline is hidden
REDETECT_HIDDEN = 0.5
# share of the particles proposed at a detection
REDETECT_SHARE = 0.25
# a detection must gain at least this share of the region's area (in pixels of full contrast): a sliver of
# the object coming out, not an empty stretch of occluder (gain 0) or background (negative).  On the occluder
# kind's development seeds 0.15 waited too long (4 frames of one sequence lost), 0.05 lost none
MIN_GAIN_SHARE = 0.05
# searched over the whole frame after the contrast faded (many more placements for noise to win at), a
# detection must gain this much more
FADED_GAIN_SHARE = 0.25


@dataclass(frozen=True)
class Detection:
    """Where the shifted region gains most: its centroid (row, column) in window coordinates, and the gain."""

    centre: np.ndarray
    gain: float


def detect(gain, region, margin, min_share=MIN_GAIN_SHARE):
    """The shift of ``region`` over the window with the largest summed ``gain``; None if it gains too little.

    Parameters
    ----------
    gain : (M, N) ndarray
        Per-pixel gain of being inside (:func:`~pfseg.levelset.energy.region_gain`).
    region : (M, N) bool ndarray
        The region to shift (the last estimate on the window).
    margin : int
        The shifted region keeps this many pixels from the window's edges
        (the level sets' reach).
    min_share : float
        The least gain, as a share of the region's area, that is a detection.

    Returns
    -------
    Detection or None
    """
    gain = np.asarray(gain, dtype=np.float64)
    region = np.asarray(region, dtype=bool)
    if gain.shape != region.shape:
        raise ValueError(f"gain and region must have the same shape, got {gain.shape} and {region.shape}")
    rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
    if len(rows) == 0:
        return None
    box = region[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    h, w = box.shape
    m = int(margin)
    inner = gain[m : gain.shape[0] - m, m : gain.shape[1] - m]
    if inner.shape[0] < h or inner.shape[1] < w:
        return None
    # score[i, j] = sum of gain under the box placed with its corner at (m + i, m + j)
    score = valid_correlation(inner, box.astype(np.float64))
    i, j = np.unravel_index(int(np.argmax(score)), score.shape)
    best = float(score[i, j])
    area = float(box.sum())
    if best < min_share * area:
        return None
    rr, cc = np.nonzero(box)
    centre = np.array([m + i + rr.mean(), m + j + cc.mean()])
    return Detection(centre=centre, gain=best)


def valid_correlation(image, kernel):
    """``out[i, j] = sum(image[i:i + h, j:j + w] * kernel)`` for every placement inside ``image`` (FFT).

    NumPy's FFT rather than ``scipy.signal.fftconvolve``: importing
    ``scipy.signal`` costs ~0.3 s at every start of pfseg, for one call per
    occluded frame.  The circular correlation of the image's size does not
    wrap at the valid placements.
    """
    H, W = image.shape
    h, w = kernel.shape
    spectrum = np.fft.rfft2(image) * np.conj(np.fft.rfft2(kernel, s=(H, W)))
    return np.fft.irfft2(spectrum, s=(H, W))[: H - h + 1, : W - w + 1]
