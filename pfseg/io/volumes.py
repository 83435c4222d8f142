"""Volumes and DICOM series as raw frames: read whole, or (a large volume sliced along z) a slab at a time.

SimpleITK's ``ImageFileReader`` reads a region of a file without the rest
for some formats only (measured, one 512 x 512 slice of a 200-slice int16
volume: 1.5 ms from .mha/.mhd, 2.9 ms from .nii, 18 ms on average from
.nii.gz, whose stream is decompressed up to the slice, resident memory +4
MB; but a compressed .mha and any .nrrd are read whole for every region,
108 ms a slice).  Only the first three are streamed, and a .nii.gz is first
unpacked once into a temporary .nii (its slabs read from the gzip stream
would decompress it up to each: 200 slices of 512 x 512 took 1.7 s a pass
instead of 0.03 s, a cost that grows with the square of the length).
"""

from __future__ import annotations

import gzip
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np
import SimpleITK as sitk

from ..errors import PfsegError
from .axes import AXES
from .common import held, short_reason
from .frames import InMemory, Streamed


def read_sitk_image(path: Path) -> sitk.Image:
    try:
        return sitk.ReadImage(str(path))
    except RuntimeError as exc:
        raise PfsegError(f"cannot read volume {str(path)!r} ({short_reason(exc)})") from None


def _check_volume(dimension: int, components: int, what: str):
    if dimension != 3 or components != 1:
        raise PfsegError(
            f"{what}: expected a 3-D scalar volume, got {dimension}-D with {components} component(s) per voxel"
        )


def _geometry(img) -> dict:
    return dict(
        size=tuple(int(s) for s in img.GetSize()),
        spacing=tuple(img.GetSpacing()),
        origin=tuple(img.GetOrigin()),
        direction=tuple(img.GetDirection()),
    )


def volume_frames(img: sitk.Image, axis: str, what: str):
    """Raw frames (T, M, N) of a 3-D SimpleITK image sliced along ``axis``, in the image's own type, and its geometry."""
    _check_volume(img.GetDimension(), img.GetNumberOfComponentsPerPixel(), what)
    frames = np.moveaxis(sitk.GetArrayViewFromImage(img), AXES[axis], 0)
    return held(np.array(frames, order="C")), _geometry(img)


# the MetaImage header keys that end the header, and the one that says the data is compressed
_META_DATA_KEY = "elementdatafile"
_META_COMPRESSED_KEY = "compresseddata"


def _streams(path: Path) -> bool:
    """Whether SimpleITK reads a region of ``path`` without the rest of it (the module docstring)."""
    name = path.name.lower()
    if name.endswith((".nii", ".nii.gz")):
        return True
    if not name.endswith((".mha", ".mhd")):
        return False
    with open(path, "rb") as f:
        for raw in f:
            key, _, value = raw.decode("latin-1").partition("=")
            key = key.strip().lower()
            if key == _META_COMPRESSED_KEY:
                return value.strip().lower() != "true"
            if key == _META_DATA_KEY:
                return True
    return True


def volume_source(path: Path, axis: str, stream_above_mb: float):
    """(source, geometry) of a volume file: streamed along z when its frames as float32 exceed ``stream_above_mb``
    and SimpleITK can read the file a region at a time (:func:`_streams`)."""
    what = f"volume {str(path)!r}"
    reader = sitk.ImageFileReader()
    reader.SetFileName(str(path))
    try:
        reader.ReadImageInformation()
    except RuntimeError as exc:
        raise PfsegError(f"cannot read volume {str(path)!r} ({short_reason(exc)})") from None
    _check_volume(reader.GetDimension(), reader.GetNumberOfComponents(), what)
    size = [int(s) for s in reader.GetSize()]
    if axis != "z" or 4.0 * np.prod(size) / 2**20 <= stream_above_mb or not _streams(path):
        raw, geometry = volume_frames(read_sitk_image(path), axis, what)
        return InMemory(raw), geometry
    unpacked = _unpacked(path) if path.name.lower().endswith(".gz") else None
    if unpacked is not None:
        reader.SetFileName(str(unpacked))

    def read(start, stop):
        reader.SetExtractIndex([0, 0, int(start)])
        reader.SetExtractSize([size[0], size[1], int(stop - start)])
        try:
            return held(sitk.GetArrayFromImage(reader.Execute()))
        except RuntimeError as exc:
            raise PfsegError(f"cannot read slices {start}-{stop - 1} of {what} ({short_reason(exc)})") from None

    dtype = read(0, 1).dtype
    geometry = _geometry(reader)
    source = Streamed(size[2], (size[1], size[0]), dtype, read)
    if unpacked is not None:  # the unpacked copy lives as long as the frames read from it
        weakref.finalize(source, shutil.rmtree, unpacked.parent, True)
    return source, geometry


# bytes copied at a time while unpacking
_UNPACK_CHUNK = 16 << 20


def _unpacked(path: Path) -> Path:
    """``path`` (a .nii.gz) decompressed into a new temporary folder (the system's, TMPDIR); its .nii there."""
    folder = Path(tempfile.mkdtemp(prefix="pfseg-frames-"))
    target = folder / path.name[: -len(".gz")]
    try:
        with gzip.open(path, "rb") as packed, open(target, "wb") as out:
            shutil.copyfileobj(packed, out, _UNPACK_CHUNK)
    except (OSError, EOFError) as exc:
        shutil.rmtree(folder, ignore_errors=True)
        raise PfsegError(
            f"cannot unpack volume {str(path)!r} to read it a slab at a time ({short_reason(exc)}); free space "
            f"in {tempfile.gettempdir()!r} (or set TMPDIR), or raise input.stream_above_mb to hold it in memory"
        ) from None
    return target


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
    """Raw frames and geometry of a DICOM series (read whole: slice order and geometry come from all files)."""
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(files)
    try:
        img = reader.Execute()
    except RuntimeError as exc:
        raise PfsegError(f"cannot read DICOM series {series} in {str(folder)!r} ({short_reason(exc)})") from None
    if img.GetDimension() == 2:
        img = sitk.JoinSeries(img)
    return volume_frames(img, axis, f"DICOM series {series}")
