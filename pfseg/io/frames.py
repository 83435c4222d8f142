"""The frames of a sequence, normalised one at a time from their stored values, held in memory or streamed.

A reader hands over a *source* of raw frames in the input's own type
(uint8, int16, float32, ...): an array it decoded (:class:`InMemory`) or a
file it can read a slab of slices at a time (:class:`Streamed`).
:func:`intensity_of` makes one pass over the source for the map to [0, 1]
(robust percentiles or a fixed window) and the NaN policy; :class:`Frames`
then gives each frame as float32 in [0, 1] when it is asked for.

Why not one float32 array: a 200-slice 512 x 512 CT held as float32 is
210 MB, twice its int16 values, four times an 8-bit video; a 2000-slice one
is 2 GB.  The tracker reads each frame once, so nothing needs them all at
once.  The float32 arithmetic (convert, subtract, divide, clip) and the
percentile subsample are those of a whole-array normalisation, so a frame
is bit for bit what it was when the sequence was one array.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import PfsegError

# percentiles of a long sequence from an even subsample of about this many voxels
PERCENTILE_SAMPLES = 1 << 22
# frames a streamed source decodes per read (a compressed file is decompressed up to the slab each time)
SLAB_FRAMES = 32
# a frame list in an error message names at most this many frames
SHOWN_FRAMES = 10


class InMemory:
    """Raw frames held as one (T, M, N) array of the input's own type."""

    def __init__(self, raw: np.ndarray):
        if raw.ndim != 3:
            raise ValueError(f"raw frames must be (T, M, N), got shape {raw.shape}")
        self.raw = raw
        self.shape = tuple(int(s) for s in raw.shape)
        self.dtype = raw.dtype

    def frame(self, t: int) -> np.ndarray:
        return self.raw[t]


class Streamed:
    """Raw frames read from a file a slab at a time: ``read(start, stop)`` returns frames (stop - start, M, N).

    The last slab read is kept, so reading frames in order (forward or
    backward from a key frame) reads each slab once.
    """

    def __init__(self, n_frames: int, frame_shape, dtype, read, slab=SLAB_FRAMES):
        self.shape = (int(n_frames), int(frame_shape[0]), int(frame_shape[1]))
        self.dtype = np.dtype(dtype)
        self._read = read
        self._slab = max(1, int(slab))
        self._cached: tuple[int, np.ndarray] = (-1, np.empty((0,)))  # (first frame of the slab held, the slab)

    def frame(self, t: int) -> np.ndarray:
        start = (t // self._slab) * self._slab
        if self._cached[0] != start:
            block = self._read(start, min(start + self._slab, self.shape[0]))
            if block.shape[1:] != self.shape[1:] or len(block) != min(self._slab, self.shape[0] - start):
                raise PfsegError(f"frames {start}-{start + len(block) - 1} changed size while being read")
            self._cached = (start, block)
        return self._cached[1][t - start]


@dataclass(frozen=True)
class Intensity:
    """The map from stored values to [0, 1]: ``clip((v - lo) / (hi - lo), 0, 1)``, and the NaN fills.

    ``fills`` maps a frame holding NaN/Inf voxels to the median of its
    finite values, which replaces them (``input.nan: fill``).
    """

    lo: float
    hi: float
    fills: dict = field(default_factory=dict)


def _float32(raw: np.ndarray) -> np.ndarray:
    """``raw`` as a new float32 array (values beyond float32's range become inf, refused where it matters)."""
    with np.errstate(over="ignore"):
        return raw.astype(np.float32)


def _filled(frame: np.ndarray, fill):
    """``frame`` (float32, its own) with non-finite voxels set to ``fill`` (in place), when there is one."""
    if fill is not None:
        frame[~np.isfinite(frame)] = fill
    return frame


def intensity_of(
    source, what: str, window=None, percentiles=(1.0, 99.0), nan="refuse", stats_dtype=np.float32
) -> Intensity:
    """One pass over ``source``: the NaN check (or fills) and the intensity window.

    The window is ``window`` when given, else the ``percentiles`` of an even
    subsample of every voxel (every ``step``-th of the sequence in raster
    order); a constant sequence gets a unit window.  NaN/Inf voxels are an
    error naming their frames, or (``nan="fill"``) are replaced by the median
    of their frame's finite values (in float32).  ``stats_dtype`` is the type
    the values are measured in: float32 for inputs pfseg reads as float32
    (volumes, DICOM, TIFF, image folders), float64 for those it decodes as
    float64 (video, a single image, :func:`~pfseg.io.readers.normalise` of a
    float64 array); a fill turns the measurement to float32, as filling the
    whole array did.
    """
    T, M, N = source.shape
    step = max(1, T * M * N // PERCENTILE_SAMPLES)
    samples, fills, bad_frames, bad_count = [], {}, [], 0
    lo_all, hi_all = np.inf, -np.inf
    for t in range(T):
        with np.errstate(over="ignore"):
            values = source.frame(t).astype(stats_dtype)
        bad = ~np.isfinite(values)
        if bad.any():
            bad_frames.append(t)
            bad_count += int(bad.sum())
            if nan == "fill":
                values = _float32(values)
                finite = values[np.isfinite(values)]
                if finite.size == 0:
                    raise PfsegError(f"{what}: frame {t} holds no finite value at all; input.nan: fill cannot fill it")
                fills[t] = np.median(finite)
                values[~np.isfinite(values)] = fills[t]
        if window is not None or bad_frames and nan != "fill":
            continue
        # the voxels of the whole sequence's every step-th one that fall in this frame
        first = (-t * M * N) % step
        samples.append(values.reshape(-1)[first::step])
        lo_all, hi_all = min(lo_all, values.min()), max(hi_all, values.max())
    if bad_frames and nan != "fill":
        shown = ", ".join(str(t) for t in bad_frames[:SHOWN_FRAMES]) + (
            ", ..." if len(bad_frames) > SHOWN_FRAMES else ""
        )
        raise PfsegError(
            f"{what} has {bad_count} NaN/Inf values in {len(bad_frames)} frame(s): {shown}; "
            "fill or mask them before tracking, or set input.nan: fill"
        )
    if window is not None:
        lo, hi = float(window[0]), float(window[1])
        return Intensity(lo, hi if hi > lo else lo + 1.0, fills)
    measured = np.float32 if fills else stats_dtype  # after a fill the whole sequence was float32
    lo, hi = (float(v) for v in np.percentile(np.concatenate(samples).astype(measured, copy=False), percentiles))
    if hi <= lo:
        lo, hi = float(np.asarray(lo_all).astype(measured)), float(np.asarray(hi_all).astype(measured))
    if hi <= lo:
        hi = lo + 1.0  # a constant sequence: any scale keeps it constant
    return Intensity(lo, hi, fills)


class Frames:
    """(T, M, N) float32 frames in [0, 1], each made from its stored values when asked for.

    ``frames[t]`` is frame ``t`` (a new array); any other index, and
    ``np.asarray(frames)``, build the whole (T, M, N) array (for small
    sequences and tests: the pipeline reads frames one at a time).
    """

    ndim = 3
    dtype = np.dtype(np.float32)

    def __init__(self, source, intensity: Intensity):
        self.source = source
        self.intensity = intensity
        self.shape = source.shape

    def __len__(self) -> int:
        return self.shape[0]

    def __iter__(self):
        return (self.frame(t) for t in range(len(self)))

    def frame(self, t: int) -> np.ndarray:
        """Frame ``t`` as float32 in [0, 1] (the float32 arithmetic of normalising the whole array at once)."""
        t = int(t)
        if not -len(self) <= t < len(self):
            raise IndexError(f"frame {t} of a sequence of {len(self)}")
        t %= len(self)
        it = self.intensity
        out = _filled(_float32(self.source.frame(t)), it.fills.get(t))
        out -= np.float32(it.lo)
        out /= np.float32(it.hi - it.lo)
        np.clip(out, 0.0, 1.0, out=out)
        return out

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            return self.frame(key)
        return np.asarray(self)[key]

    def __array__(self, dtype=None, copy=None):
        out = np.empty(self.shape, dtype=np.float32)
        for t in range(len(self)):
            out[t] = self.frame(t)
        return out if dtype is None else out.astype(dtype)

    @property
    def streamed(self) -> bool:
        return isinstance(self.source, Streamed)
