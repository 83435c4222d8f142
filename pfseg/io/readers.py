"""Readers: every input kind becomes a :class:`Sequence` of float frames in [0, 1] plus geometry.

Input kinds (docs/method.md, section 1): a folder of 2-D images, a multi-page
TIFF, a 3-D volume SimpleITK reads, a DICOM series folder, a video file.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import PfsegError
from .common import (  # noqa: F401  (re-exported: the readers' names since the first release)
    AXES,
    IMAGE_EXTS,
    VIDEO_EXTS,
    VOLUME_EXTS,
    Geometry,
    Sequence,
    file_ext,
    held,
    short_reason,
)
from .frames import Frames, InMemory, Streamed, intensity_of


def natural_key(name: str):
    """Sort key that orders ``2.png`` before ``10.png``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def to_grey(arr: np.ndarray, name: str) -> np.ndarray:
    """A 2-D array from a grey, grey+alpha, RGB or RGBA image: integer grey stays integer, the rest float64."""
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
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8)
    # integers are kept in their own type (the frames are made float32 one at a time); float as float64
    return arr if np.issubdtype(arr.dtype, np.integer) else arr.astype(np.float64)


def _decode_2d(path: Path) -> np.ndarray:
    """One image file's array as decoded: (rows, columns) or (rows, columns, channels)."""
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
    return arr[0] if arr.ndim == 3 and arr.shape[0] == 1 else arr


def read_image_2d(path: Path) -> np.ndarray:
    """One 2-D image file as a grey array in its own intensity units (:func:`to_grey`)."""
    return to_grey(_decode_2d(path), str(path))


def read_mask_2d(path: Path, union: bool = False) -> np.ndarray:
    """One mask or label image file: a colour one whose colour channels are equal is read as one of them.

    Not through :func:`to_grey`: its weighted sum turns a white 255 into
    254.99..., which is no label value. With ``union`` (every non-zero
    pixel one object) a colour mask is inside wherever any colour channel
    is non-zero, and so is one drawn in a single colour (a red outline on
    black); one of several colours whose channels differ is refused, as
    its colours are no label values.
    """
    arr = _decode_2d(path)
    if arr.ndim == 3 and arr.shape[-1] in (2, 3, 4):
        colour = arr[..., : 1 if arr.shape[-1] == 2 else 3]  # alpha left out
        inside = (colour != 0).any(axis=-1)
        if union or len(np.unique(colour[inside], axis=0)) <= 1:
            return inside.astype(np.uint8)
        if not (colour == colour[..., :1]).all():
            raise PfsegError(
                f"{str(path)!r}: a colour mask whose channels differ ({arr.shape[-1]} channels), so its colours "
                "are no label values; save it as a grey or label image, or set init.labels: union to take "
                "every non-black pixel as one object"
            )
        arr = colour[..., 0]
    return to_grey(arr, str(path))


NAN_POLICIES = ("refuse", "fill")

# sequences whose frames would take more than this many MB as float32 are read from their file a slab at a
# time where the file allows it (volumes sliced along z, image folders) rather than held in memory
STREAM_ABOVE_MB = 128.0


def normalise(frames: np.ndarray, window=None, percentiles=(1.0, 99.0)):
    """Map a (T, M, N) array's intensities to [0, 1] as :func:`read_sequence` does its frames.

    Returns
    -------
    frames : (T, M, N) float32 ndarray
    (lo, hi) : the input intensities mapped to 0 and 1
    """
    frames = np.asarray(frames)
    source = InMemory(frames)
    # measured in the array's own precision: float32 stays float32, anything else as float64
    stats = np.float32 if frames.dtype == np.float32 else np.float64
    intensity = intensity_of(source, "frames", window, percentiles, stats_dtype=stats)
    return np.asarray(Frames(source, intensity)), (intensity.lo, intensity.hi)


def _folder_frame(path: Path):
    """(grey frame, the file's decoded type) of one image of a folder: the type before colour is made grey."""
    raw = _decode_2d(path)
    return to_grey(raw, str(path)), raw.dtype


def _check_frame(frame, first, name, first_name, what):
    """Every frame of a folder as the first: the same rows x columns and, for integer files, the same type."""
    (arr, dtype), (ref, ref_dtype) = frame, first
    if arr.shape != ref.shape:
        raise PfsegError(
            f"{what}: frames differ in size ({first_name} is {ref.shape[0]}x{ref.shape[1]}, "
            f"{name} is {arr.shape[0]}x{arr.shape[1]}); all frames must have the same rows x columns"
        )
    # 8- and 16-bit files would share one intensity scale, the 8-bit ones flat in it (colour or grey alike)
    if np.issubdtype(dtype, np.integer) and np.issubdtype(ref_dtype, np.integer) and dtype != ref_dtype:
        raise PfsegError(
            f"{what}: frames differ in type ({first_name} is {ref_dtype}, {name} is {dtype}); "
            "save every frame with the same bit depth"
        )


def _image_files(folder: Path) -> list:
    files = sorted(
        (p for p in folder.iterdir() if p.is_file() and file_ext(p) in IMAGE_EXTS), key=lambda p: natural_key(p.name)
    )
    if not files:
        raise PfsegError(f"folder {str(folder)!r} holds no images ({', '.join(IMAGE_EXTS)}) and no DICOM series")
    return files


def read_image_folder(folder: Path):
    """(T, M, N) raw frames of a folder of 2-D images, in natural name order, and the file names."""
    files = _image_files(folder)
    return _folder_source(folder, files, stream=False).raw, [p.name for p in files]


def _folder_source(folder: Path, files: list, stream: bool, first=None):
    """The frames of ``files`` held in memory, or (``stream``) read from them a slab at a time.

    ``first`` is the first file already read (:func:`_folder_frame`), if it is.
    """
    what = f"folder {str(folder)!r}"
    first = _folder_frame(files[0]) if first is None else first

    def read(start, stop):
        frames = [first if k == 0 else _folder_frame(files[k]) for k in range(start, stop)]
        for frame, path in zip(frames, files[start:stop]):
            _check_frame(frame, first, path.name, files[0].name, what)
        return held(np.stack([grey for grey, _ in frames]))

    if not stream:
        return InMemory(read(0, len(files)))
    # streamed slabs are float32 whatever the files' type
    return Streamed(len(files), first[0].shape, np.float32, lambda a, b: read(a, b).astype(np.float32, copy=False))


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
    return held(arr.astype(np.uint8) if arr.dtype == np.bool_ else arr), [f"page {i}" for i in range(arr.shape[0])]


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
    return np.stack(arrays).astype(np.float64), [f"frame {i}" for i in range(len(arrays))]


SLICED_KINDS = ("volume", "dicom")  # the inputs --axis slices; the others are 2-D frames already


def _source_of(path: Path, axis, series, stream_above_mb):
    """(source, kind, names, geometry keywords, mask extension) of any supported input."""
    from .volumes import dicom_series, read_dicom, volume_source

    if path.is_dir():
        found = dicom_series(path, series)
        if found is not None:
            files, uid = found
            raw, geometry_kw = read_dicom(path, files, uid, axis)
            return InMemory(held(raw)), "dicom", [Path(f).name for f in files], geometry_kw, ".mha"
        if series is not None:
            raise PfsegError(f"--series given but {str(path)!r} holds no DICOM series")
        files = _image_files(path)
        first = _folder_frame(files[0])
        stream = 4.0 * len(files) * first[0].size / 2**20 > stream_above_mb
        return _folder_source(path, files, stream, first), "folder", [p.name for p in files], {}, None
    ext = file_ext(path)
    if ext in (".tif", ".tiff"):
        raw, names = read_multipage_tiff(path)
        return InMemory(raw), "tiff", names, {}, None
    if ext in VOLUME_EXTS:
        source, geometry_kw = volume_source(path, axis, stream_above_mb)
        return source, "volume", [f"{axis}={i}" for i in range(source.shape[0])], geometry_kw, ext
    if ext in VIDEO_EXTS:
        raw, names = read_video(path)
        return InMemory(raw), "video", names, {}, None  # float64: measured so, then held as float32
    if ext in IMAGE_EXTS:
        return InMemory(read_image_2d(path)[None].astype(np.float64)), "image", [path.name], {}, None
    raise PfsegError(
        f"input {str(path)!r}: unknown file type {ext!r}; expected a folder, "
        f"{', '.join(VOLUME_EXTS + ('.tif',) + VIDEO_EXTS)}"
    )


def read_sequence(
    path,
    axis="z",
    series=None,
    window=None,
    percentiles=(1.0, 99.0),
    nan="refuse",
    stream_above_mb=STREAM_ABOVE_MB,
) -> Sequence:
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
    stream_above_mb : float
        Frames that would take more than this as float32 are read from the
        file a slab at a time (volumes sliced along z, image folders) instead
        of held in memory; the frames are the same either way.
    """
    if axis not in AXES:
        raise PfsegError(f"axis must be one of x, y, z; got {axis!r}")
    path = Path(path)
    if not path.exists():
        raise PfsegError(f"input {str(path)!r} does not exist")
    if series is not None and not path.is_dir():
        raise PfsegError(f"--series picks a DICOM series in a folder, and {str(path)!r} is a file; leave it out")
    source, kind, names, geometry_kw, mask_ext = _source_of(path, axis, series, stream_above_mb)
    if axis != "z" and kind not in SLICED_KINDS:
        raise PfsegError(
            f"--axis {axis} slices a volume, and {str(path)!r} ({kind}) holds 2-D frames; leave input.axis at z"
        )
    if source.shape[1] < 4 or source.shape[2] < 4:
        raise PfsegError(
            f"input {str(path)!r}: frames of {source.shape[1]}x{source.shape[2]} pixels are too small "
            "(need at least 4x4); for a volume, check --axis"
        )
    # video and single images were decoded as float64 and measured so; everything else as float32
    decoded = source.dtype == np.float64
    stats = np.float64 if decoded else np.float32
    intensity = intensity_of(source, f"input {str(path)!r}", window, percentiles, nan, stats_dtype=stats)
    if decoded:
        source = InMemory(held(source.raw))
    geometry = Geometry(frame_shape=tuple(source.shape[1:]), axis=axis, mask_ext=mask_ext, **geometry_kw)
    frames = Frames(source, intensity)
    return Sequence(frames, geometry, kind, str(path), names, (intensity.lo, intensity.hi))
