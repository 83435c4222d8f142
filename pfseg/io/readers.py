"""Readers: every input kind becomes a :class:`Sequence` of float frames in [0, 1] plus geometry.

Input kinds (docs/method.md, section 1): a folder of 2-D images, a multi-page
TIFF, a 3-D volume SimpleITK reads, a DICOM series folder, a video file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import SimpleITK as sitk

from ..errors import PfsegError

IMAGE_EXTS = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")
VOLUME_EXTS = (".nii.gz", ".nii", ".mha", ".mhd", ".nrrd", ".nhdr")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv")
AXES = {"z": 0, "y": 1, "x": 2}

# ITK prints warnings straight to stderr (e.g. "No Series were found" for every non-DICOM folder);
# pfseg reports problems itself, as one error line.
sitk.ProcessObject.SetGlobalWarningDisplay(False)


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
        """Stack per-frame masks (T, M, N) back into a uint8 SimpleITK image on the input grid."""
        vol = np.moveaxis(np.asarray(masks, dtype=np.uint8), 0, AXES[self.axis])
        img = sitk.GetImageFromArray(np.ascontiguousarray(vol))
        img.SetSpacing(self.spacing)
        img.SetOrigin(self.origin)
        img.SetDirection(self.direction)
        return img


@dataclass
class Sequence:
    """Frames (T, M, N) float32 in [0, 1], their geometry and where they came from."""

    frames: np.ndarray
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


def natural_key(name: str):
    """Sort key that orders ``2.png`` before ``10.png``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def file_ext(path: Path) -> str:
    """Lower-case extension, compound ones (``.nii.gz``) included."""
    name = path.name.lower()
    for ext in VOLUME_EXTS + IMAGE_EXTS + VIDEO_EXTS:
        if name.endswith(ext):
            return ext
    return path.suffix.lower()


def to_grey(arr: np.ndarray, name: str) -> np.ndarray:
    """A 2-D float array from a grey, grey+alpha, RGB or RGBA image."""
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[-1] in (2, 3, 4):
        channels = arr.shape[-1]
        arr = arr.astype(np.float64)
        if channels in (3, 4):
            from skimage.color import rgb2gray

            # float input keeps its intensity units (an integer image would be rescaled to [0, 1]); alpha ignored
            arr = rgb2gray(arr[..., :3])
        else:
            arr = arr[..., 0]
    if arr.ndim != 2:
        raise PfsegError(f"{name}: expected a 2-D image (grey or colour), got an array of shape {arr.shape}")
    return arr.astype(np.float64)


def read_image_2d(path: Path) -> np.ndarray:
    """One 2-D image file as a float64 grey array, in its own intensity units."""
    import imageio.v3 as iio
    import tifffile

    try:
        if file_ext(path) in (".tif", ".tiff"):
            arr = tifffile.imread(path)
        else:
            arr = iio.imread(path)
    except Exception as exc:  # any decoder failure means the file is unreadable
        raise PfsegError(f"cannot read image {str(path)!r} ({short_reason(exc)}); replace or remove the file") from None
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[0] == 1:
        arr = arr[0]
    return to_grey(arr, str(path))


NAN_POLICIES = ("refuse", "fill")


def _check_finite(frames: np.ndarray, what: str, nan="refuse"):
    """Refuse NaN/Inf voxels, naming the frames; or (``nan="fill"``) fill them with their frame's median."""
    bad = ~np.isfinite(frames)
    if not bad.any():
        return frames
    per_frame = bad.reshape(len(frames), -1).any(axis=1)
    where = [int(t) for t in np.flatnonzero(per_frame)]
    shown = ", ".join(str(t) for t in where[:10]) + (", ..." if len(where) > 10 else "")
    if nan != "fill":
        raise PfsegError(
            f"{what} has {int(bad.sum())} NaN/Inf values in {len(where)} frame(s): {shown}; "
            "fill or mask them before tracking, or set input.nan: fill"
        )
    frames = frames.astype(np.float32) if frames.dtype != np.float32 else frames
    for t in where:
        finite = frames[t][np.isfinite(frames[t])]
        if finite.size == 0:
            raise PfsegError(f"{what}: frame {t} holds no finite value at all; input.nan: fill cannot fill it")
        frames[t][~np.isfinite(frames[t])] = np.median(finite)
    return frames


PERCENTILE_SAMPLES = 1 << 22


def normalise(frames: np.ndarray, window=None, percentiles=(1.0, 99.0)):
    """Map intensities to [0, 1]: a fixed window, or robust percentiles over the whole sequence.

    A float32 ``frames`` is normalised in place (the readers hand over arrays
    of their own), anything else is converted once.

    Returns
    -------
    frames : (T, M, N) float32 ndarray
    (lo, hi) : the input intensities mapped to 0 and 1
    """
    if window is not None:
        lo, hi = float(window[0]), float(window[1])
    else:
        flat = frames.reshape(-1)
        # percentiles of a long sequence from an even subsample: a copy of every voxel would double the memory
        step = max(1, flat.size // PERCENTILE_SAMPLES)
        lo, hi = (float(v) for v in np.percentile(flat[::step], percentiles))
        if hi <= lo:
            lo, hi = float(frames.min()), float(frames.max())
    if hi <= lo:
        hi = lo + 1.0  # a constant sequence: any scale keeps it constant
    out = frames if frames.dtype == np.float32 else frames.astype(np.float32)
    out -= np.float32(lo)  # in place: one float32 copy of the sequence at most
    out /= np.float32(hi - lo)
    np.clip(out, 0.0, 1.0, out=out)
    return out, (lo, hi)


def _stack_frames(arrays, names, what):
    shapes = {a.shape for a in arrays}
    if len(shapes) > 1:
        first = arrays[0].shape
        odd = next(n for a, n in zip(arrays, names) if a.shape != first)
        raise PfsegError(
            f"{what}: frames differ in size ({names[0]} is {first[0]}x{first[1]}, "
            f"{odd} is {arrays[names.index(odd)].shape[0]}x{arrays[names.index(odd)].shape[1]}); "
            "all frames must have the same rows x columns"
        )
    return np.stack(arrays).astype(np.float32)


def read_image_folder(folder: Path):
    files = sorted(
        (p for p in folder.iterdir() if p.is_file() and file_ext(p) in IMAGE_EXTS), key=lambda p: natural_key(p.name)
    )
    if not files:
        raise PfsegError(f"folder {str(folder)!r} holds no images ({', '.join(IMAGE_EXTS)}) and no DICOM series")
    arrays = [read_image_2d(p) for p in files]
    names = [p.name for p in files]
    return _stack_frames(arrays, names, f"folder {str(folder)!r}"), names


def read_multipage_tiff(path: Path):
    import tifffile

    try:
        arr = np.asarray(tifffile.imread(path))
    except Exception as exc:
        raise PfsegError(f"cannot read TIFF {str(path)!r} ({short_reason(exc)})") from None
    if arr.ndim == 2:
        arr = arr[None]
    elif arr.ndim == 3 and arr.shape[-1] in (3, 4) and arr.shape[0] > 4:
        arr = arr[None]  # a single colour page
    if arr.ndim == 4:
        arr = np.stack([to_grey(a, str(path)) for a in arr])
    if arr.ndim != 3:
        raise PfsegError(f"TIFF {str(path)!r}: expected pages of 2-D images, got an array of shape {arr.shape}")
    return arr.astype(np.float32), [f"page {i}" for i in range(arr.shape[0])]


def read_sitk_image(path: Path) -> sitk.Image:
    try:
        return sitk.ReadImage(str(path))
    except RuntimeError as exc:
        raise PfsegError(f"cannot read volume {str(path)!r} ({short_reason(exc)})") from None


def volume_frames(img: sitk.Image, axis: str, what: str):
    """Frames of a 3-D SimpleITK image sliced along ``axis`` and its geometry."""
    if img.GetDimension() != 3 or img.GetNumberOfComponentsPerPixel() != 1:
        raise PfsegError(
            f"{what}: expected a 3-D scalar volume, got {img.GetDimension()}-D with "
            f"{img.GetNumberOfComponentsPerPixel()} component(s) per voxel"
        )
    with np.errstate(over="ignore"):  # values beyond float32 (a damaged file) become inf, refused as such below
        arr = sitk.GetArrayViewFromImage(img).astype(np.float32)  # float32 holds 16-bit scanner values exactly
    frames = np.moveaxis(arr, AXES[axis], 0)
    geometry = dict(
        size=tuple(int(s) for s in img.GetSize()),
        spacing=tuple(img.GetSpacing()),
        origin=tuple(img.GetOrigin()),
        direction=tuple(img.GetDirection()),
    )
    return np.ascontiguousarray(frames), geometry


def dicom_series(folder: Path, series: str | None):
    """File names of the chosen DICOM series in ``folder``, ordered by slice position."""
    ids = list(sitk.ImageSeriesReader.GetGDCMSeriesIDs(str(folder)) or [])
    if not ids:
        return None
    if series is None:
        if len(ids) > 1:
            raise PfsegError(
                f"folder {str(folder)!r} holds {len(ids)} DICOM series ({', '.join(ids)}); choose one with --series UID"
            )
        series = ids[0]
    elif series not in ids:
        raise PfsegError(f"DICOM series {series!r} is not in {str(folder)!r}; it holds {', '.join(ids)}")
    return list(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(folder), series)), series


def read_dicom(folder: Path, files, series: str, axis: str):
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(files)
    try:
        img = reader.Execute()
    except RuntimeError as exc:
        raise PfsegError(f"cannot read DICOM series {series} in {str(folder)!r} ({short_reason(exc)})") from None
    if img.GetDimension() == 2:
        img = sitk.JoinSeries(img)
    return volume_frames(img, axis, f"DICOM series {series}")


def read_video(path: Path):
    try:
        import imageio.v3 as iio
        import imageio_ffmpeg  # noqa: F401  (imageio needs it for ffmpeg)
    except ImportError:
        raise PfsegError(f"reading video {str(path)!r} needs the optional extra: pip install 'pfseg[video]'") from None
    try:
        arrays = [to_grey(f, str(path)) for f in iio.imiter(path, plugin="FFMPEG")]
    except Exception as exc:
        raise PfsegError(f"cannot read video {str(path)!r} ({short_reason(exc)})") from None
    if not arrays:
        raise PfsegError(f"video {str(path)!r} has no frames")
    return np.stack(arrays), [f"frame {i}" for i in range(len(arrays))]


def read_sequence(path, axis="z", series=None, window=None, percentiles=(1.0, 99.0), nan="refuse") -> Sequence:
    """Read any supported input into a normalised :class:`Sequence`.

    Parameters
    ----------
    path : str or Path
        Image folder, DICOM folder, multi-page TIFF, volume or video file.
    axis : {'x', 'y', 'z'}
        Volume axis to slice along (image axes; z is the first axis of the
        (z, y, x) array SimpleITK returns).
    series : str, optional
        DICOM SeriesInstanceUID, needed when a folder holds several.
    window : (lo, hi), optional
        Fixed intensity window instead of robust percentiles.
    percentiles : (lo, hi)
        Percentiles mapped to 0 and 1 when no window is given.
    nan : {'refuse', 'fill'}
        NaN/Inf voxels are an error naming their frames, or are filled with
        the median of their frame's finite values.
    """
    if axis not in AXES:
        raise PfsegError(f"axis must be one of x, y, z; got {axis!r}")
    path = Path(path)
    if not path.exists():
        raise PfsegError(f"input {str(path)!r} does not exist")
    geometry_kw = {}
    mask_ext = None
    if path.is_dir():
        found = dicom_series(path, series)
        if found is not None:
            files, uid = found
            frames, geometry_kw = read_dicom(path, files, uid, axis)
            kind, names, mask_ext = "dicom", [Path(f).name for f in files], ".mha"
        else:
            if series is not None:
                raise PfsegError(f"--series given but {str(path)!r} holds no DICOM series")
            frames, names = read_image_folder(path)
            kind = "folder"
    else:
        ext = file_ext(path)
        if ext in (".tif", ".tiff"):
            frames, names = read_multipage_tiff(path)
            kind = "tiff"
        elif ext in VOLUME_EXTS:
            frames, geometry_kw = volume_frames(read_sitk_image(path), axis, f"volume {str(path)!r}")
            kind, mask_ext = "volume", ext
            names = [f"{axis}={i}" for i in range(frames.shape[0])]
        elif ext in VIDEO_EXTS:
            frames, names = read_video(path)
            kind = "video"
        elif ext in IMAGE_EXTS:
            frames, names = read_image_2d(path)[None], [path.name]
            kind = "image"
        else:
            raise PfsegError(
                f"input {str(path)!r}: unknown file type {ext!r}; expected a folder, "
                f"{', '.join(VOLUME_EXTS + ('.tif',) + VIDEO_EXTS)}"
            )
    if frames.shape[1] < 4 or frames.shape[2] < 4:
        raise PfsegError(
            f"input {str(path)!r}: frames of {frames.shape[1]}x{frames.shape[2]} pixels are too small "
            "(need at least 4x4); for a volume, check --axis"
        )
    frames = _check_finite(frames, f"input {str(path)!r}", nan)
    normed, rng = normalise(frames, window, percentiles)
    geometry = Geometry(frame_shape=tuple(normed.shape[1:]), axis=axis, mask_ext=mask_ext, **geometry_kw)
    return Sequence(frames=normed, geometry=geometry, kind=kind, path=str(path), names=names, intensity_range=rng)
