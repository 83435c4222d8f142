"""Volumes and DICOM series as raw frames: read whole, or (a large volume sliced along z) a slab at a time.

SimpleITK's ``ImageFileReader`` reads a region of the file without the
rest for every format pfseg reads (measured: one 512 x 512 slice of a
200-slice volume in 1.5-3 ms from .mha/.nii, 18 ms from .nii.gz, whose
stream is decompressed up to the slice; the resident memory grew by 4 MB).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import SimpleITK as sitk

from ..errors import PfsegError
from .frames import InMemory, Streamed
from .readers import AXES, _held, short_reason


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
    return _held(np.array(frames, order="C")), _geometry(img)


def volume_source(path: Path, axis: str, stream_above_mb: float):
    """(source, geometry) of a volume file: streamed along z when its frames as float32 exceed ``stream_above_mb``."""
    what = f"volume {str(path)!r}"
    reader = sitk.ImageFileReader()
    reader.SetFileName(str(path))
    try:
        reader.ReadImageInformation()
    except RuntimeError as exc:
        raise PfsegError(f"cannot read volume {str(path)!r} ({short_reason(exc)})") from None
    _check_volume(reader.GetDimension(), reader.GetNumberOfComponents(), what)
    size = [int(s) for s in reader.GetSize()]
    if axis != "z" or 4.0 * np.prod(size) / 2**20 <= stream_above_mb:
        raw, geometry = volume_frames(read_sitk_image(path), axis, what)
        return InMemory(raw), geometry

    def read(start, stop):
        reader.SetExtractIndex([0, 0, int(start)])
        reader.SetExtractSize([size[0], size[1], int(stop - start)])
        try:
            return _held(sitk.GetArrayFromImage(reader.Execute()))
        except RuntimeError as exc:
            raise PfsegError(f"cannot read slices {start}-{stop - 1} of {what} ({short_reason(exc)})") from None

    dtype = read(0, 1).dtype
    geometry = _geometry(reader)
    return Streamed(size[2], (size[1], size[0]), dtype, read), geometry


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
