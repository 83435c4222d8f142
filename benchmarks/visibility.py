"""Which frames show the object at all: the truth's contrast against its surroundings over the pixel noise.

A frame whose object has no contrast (a reversal passing through zero, an
object in deep shade under the same noise) cannot be segmented by anything
that reads the frame; a lost share that counts those frames measures the
sequence, not the tracker. The robust benchmark counts lost frames both
ways and says how many frames the visible count leaves out.

Per frame: ``|mean(truth) - mean(ring)| / sigma``, the ring the pixels
within ``RING_PX`` outside the truth, ``sigma`` the frame's pixel noise
from the median absolute difference of horizontal neighbours (robust to
the object's edges and to smooth illumination fields, which change little
from one pixel to the next; the generators add white noise after the blur).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

VISIBLE_CNR = 1.0  # per-pixel contrast-to-noise below which a frame counts as not showing the object
RING_PX = 3
# the median of |x - y| for x, y independent N(0, s^2) is 0.6745 * sqrt(2) * s
MAD_OF_DIFFERENCE = 0.6745 * np.sqrt(2.0)


def pixel_noise(frame) -> float:
    """The std of a frame's white noise, from the median absolute difference of horizontal neighbours."""
    frame = np.asarray(frame, dtype=np.float64)
    return float(np.median(np.abs(np.diff(frame, axis=1)))) / MAD_OF_DIFFERENCE


def frame_cnr(frame, truth) -> float:
    """Contrast-to-noise of the truth (M, N) against the ring around it in ``frame`` (M, N); nan if empty."""
    truth = np.asarray(truth, dtype=bool)
    if not truth.any():
        return float("nan")
    ring = ndimage.binary_dilation(truth, iterations=RING_PX) & ~truth
    if not ring.any():  # the object fills the frame
        return float("nan")
    frame = np.asarray(frame, dtype=np.float64)
    noise = pixel_noise(frame)
    contrast = abs(float(frame[truth].mean()) - float(frame[ring].mean()))
    return contrast / noise if noise > 0 else float("inf")


def sequence_cnr(frames, truth) -> np.ndarray:
    """(T,) contrast-to-noise of every frame of ``frames`` (T, M, N) against ``truth`` (T, M, N); nan where empty."""
    if np.shape(frames) != np.shape(truth):
        raise ValueError(f"frames {np.shape(frames)} and truth {np.shape(truth)} differ in shape")
    return np.array([frame_cnr(f, t) for f, t in zip(frames, truth)])
