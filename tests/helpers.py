"""Builders of small test inputs: synthetic sequences and every input format pfseg reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import SimpleITK as sitk
from skimage import io as skio

from pfseg.metrics import dice  # noqa: F401  (the tests import it from here: one Dice)


def disk(shape, row, col, radius):
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    return (rr - row) ** 2 + (cc - col) ** 2 <= radius**2


def moving_disk_sequence(n_frames=6, shape=(40, 48), noise=0.05, seed=0, dr=1.0, dc=1.5, radius=8.0):
    """A bright disk drifting over a dark noisy background: frames in [0, 1] and truth masks."""
    rng = np.random.default_rng(seed)
    truth = np.stack([disk(shape, 15 + dr * t, 16 + dc * t, radius + 0.3 * t) for t in range(n_frames)])
    frames = np.clip(0.2 + 0.6 * truth + rng.normal(0, noise, truth.shape), 0, 1)
    return frames, truth


def to_uint8(frames):
    return (np.clip(frames, 0, 1) * 255).round().astype(np.uint8)


def write_png_folder(folder: Path, frames, names=None):
    folder.mkdir(parents=True, exist_ok=True)
    names = names or [f"{t}.png" for t in range(len(frames))]
    for f, n in zip(to_uint8(frames), names):
        skio.imsave(folder / n, f, check_contrast=False)
    return folder


def volume_image(vol, spacing=(0.8, 0.9, 2.5), origin=(10.0, -20.0, 5.0), direction=None):
    img = sitk.GetImageFromArray(np.ascontiguousarray(vol))
    img.SetSpacing(spacing)
    img.SetOrigin(origin)
    if direction is not None:
        img.SetDirection(direction)
    return img


def write_volume(path: Path, vol, **geometry):
    img = volume_image(vol, **geometry)
    sitk.WriteImage(img, str(path))
    return img


def write_dicom_series(
    folder: Path, vol, spacing=(0.8, 0.9, 2.5), origin=(10.0, -20.0, 5.0), series_uid=None, shuffle_seed=3
):
    """One slice per file, file names shuffled so that only the positions give the order."""
    folder.mkdir(parents=True, exist_ok=True)
    img = volume_image(np.asarray(vol, dtype=np.int16), spacing, origin)
    uid = series_uid or "1.2.826.0.1.3680043.2.1125.1.99.1"
    d = img.GetDirection()
    orientation = "\\".join(str(v) for v in (d[0], d[3], d[6], d[1], d[4], d[7]))
    order = np.random.default_rng(shuffle_seed).permutation(img.GetDepth())
    writer = sitk.ImageFileWriter()
    writer.KeepOriginalImageUIDOn()
    for i in range(img.GetDepth()):
        s = img[:, :, i]
        for tag, value in (
            ("0008|0060", "MR"),
            ("0020|000d", uid + ".0"),
            ("0020|000e", uid),
            ("0020|0037", orientation),
            ("0020|0013", str(i + 1)),
            ("0008|0018", f"{uid}.{i + 1}"),
            ("0018|0050", str(spacing[2])),
            ("0020|0032", "\\".join(str(v) for v in img.TransformIndexToPhysicalPoint((0, 0, i)))),
        ):
            s.SetMetaData(tag, value)
        writer.SetFileName(str(folder / f"img_{order[i]:03d}.dcm"))
        writer.Execute(s)
    return img
