"""What every reader and writer of pfseg's inputs shares: the extensions, the slicing axes, geometry, a sequence.

A leaf of :mod:`pfseg.io`: the readers of 2-D inputs (:mod:`~pfseg.io.readers`) and of volumes
(:mod:`~pfseg.io.volumes`) both build on it, neither on the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import SimpleITK as sitk

from .axes import AXES
from .frames import Frames

# ITK prints warnings straight to stderr (e.g. "No Series were found" for every non-DICOM folder);
# pfseg reports problems itself, as one error line.
sitk.ProcessObject.SetGlobalWarningDisplay(False)

IMAGE_EXTS = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")
VOLUME_EXTS = (".nii.gz", ".nii", ".mha", ".mhd", ".nrrd", ".nhdr")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv")


def short_reason(exc: Exception) -> str:
    """The informative part of a library's exception, on one line."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    useful = [line for line in lines if "ERROR" in line or "rror:" in line] or lines or [type(exc).__name__]
    text = useful[-1].replace("sitk::ERROR:", "").strip()
    return text[:200]


@dataclass(frozen=True)
class Geometry:
    """Where the frames sit in the world.

    For volumes and DICOM series: the 3-D grid (ITK order ``size``,
    ``spacing``, ``origin``, ``direction``), the slicing ``axis`` and the
    extension to write the mask volume with.  For frame inputs only the
    frame shape is known and ``size`` is None.
    """

    frame_shape: tuple
    axis: str = "z"
    size: tuple | None = None
    spacing: tuple | None = None
    origin: tuple | None = None
    direction: tuple | None = None
    mask_ext: str | None = None

    @property
    def is_volume(self) -> bool:
        return self.size is not None

    def to_dict(self) -> dict:
        return {
            "frame_shape": list(self.frame_shape),
            "axis": self.axis,
            "size": list(self.size) if self.size else None,
            "spacing": list(self.spacing) if self.spacing else None,
            "origin": list(self.origin) if self.origin else None,
            "direction": list(self.direction) if self.direction else None,
        }

    def physical_points(self, frame_index, points_rc):
        """World coordinates (x, y, z) of row/column points of one frame; None for frame inputs."""
        if not self.is_volume:
            return None
        pts = np.asarray(points_rc, dtype=float)
        zyx = np.empty((len(pts), 3))
        other = [a for a in range(3) if a != AXES[self.axis]]
        zyx[:, AXES[self.axis]] = frame_index
        zyx[:, other[0]] = pts[:, 0]
        zyx[:, other[1]] = pts[:, 1]
        ijk = zyx[:, ::-1]  # ITK index order (x, y, z)
        d = np.asarray(self.direction).reshape(3, 3)
        return np.asarray(self.origin) + (ijk * np.asarray(self.spacing)) @ d.T

    def mask_image(self, masks):
        """Stack per-frame masks (T, M, N) back into a SimpleITK image on the input grid: uint8, or uint16
        for labels above 255."""
        masks = np.asarray(masks)
        # a bool stack is its own 0/1 uint8 volume: viewed, not copied (a long volume's masks are 100s of MB)
        if masks.dtype == np.bool_:
            vol = masks.view(np.uint8)
        else:
            vol = masks.astype(np.uint16 if masks.size and masks.max() > 255 else np.uint8, copy=False)
        vol = np.moveaxis(vol, 0, AXES[self.axis])
        img = sitk.GetImageFromArray(np.ascontiguousarray(vol))
        img.SetSpacing(self.spacing)
        img.SetOrigin(self.origin)
        img.SetDirection(self.direction)
        return img


@dataclass
class Sequence:
    """Frames (T, M, N) float32 in [0, 1] (:class:`~pfseg.io.frames.Frames`, made one at a time), their
    geometry and where they came from."""

    frames: Frames
    geometry: Geometry
    kind: str
    path: str
    names: list = field(default_factory=list)
    intensity_range: tuple = (0.0, 1.0)

    def __len__(self):
        return self.frames.shape[0]

    def describe(self) -> dict:
        return {
            "path": self.path,
            "absolute_path": str(Path(self.path).resolve()),
            "kind": self.kind,
            "n_frames": len(self),
            "frame_shape": list(self.frames.shape[1:]),
            "geometry": self.geometry.to_dict(),
            "intensity_range": [float(v) for v in self.intensity_range],
            "names": self.names,
        }


def file_ext(path: Path) -> str:
    """Lower-case extension, compound ones (``.nii.gz``) included."""
    name = path.name.lower()
    for ext in VOLUME_EXTS + IMAGE_EXTS + VIDEO_EXTS:
        if name.endswith(ext):
            return ext
    return path.suffix.lower()


def held(arr: np.ndarray) -> np.ndarray:
    """Raw frames as they are held: integers in their own type, floating point as float32 (what tracking reads)."""
    if np.issubdtype(arr.dtype, np.integer) and arr.dtype.itemsize < 8 or arr.dtype == np.float32:
        return arr
    if np.issubdtype(arr.dtype, np.integer):  # 64-bit: through float64 to float32, as every frame once was
        arr = arr.astype(np.float64)
    with np.errstate(over="ignore"):  # beyond float32 (a damaged file) becomes inf, refused as such
        return arr.astype(np.float32)
