"""Writers: masks, mask volume, contours, report and overview, into an output folder made atomically."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import SimpleITK as sitk

from ..errors import PfsegError
from ..levelset import closed_length, mask_polygons, resample_closed
from .common import Geometry

# 2: the report at every output's root lists its objects in ``labels`` (one for a single region), and a
# labelled output's frames hold ``area_px`` (all objects) and ``area_px_by_label``; 1 is still read
REPORT_SCHEMA_VERSION = 2
CONTOURS_SCHEMA_VERSION = 1


def check_output_dir(out: Path, overwrite: bool, keep=()):
    """Refuse a non-empty existing output unless ``overwrite``; refuse files and unwritable parents.

    ``keep``: the paths the run reads (its input, init mask, labels file,
    the track it smooths); an output that is one of them or holds one is
    refused, because replacing the output would delete it.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise PfsegError(f"output {str(out)!r} exists and is not a folder; choose another -o")
    target = out.resolve()
    for path in keep:
        if path is None or not Path(path).exists():
            continue
        kept = Path(path).resolve()
        if kept == target or target in kept.parents:
            raise PfsegError(
                f"output folder {str(out)!r} holds the input {str(path)!r}: writing there would delete it; "
                "choose another -o"
            )
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise PfsegError(f"output folder {str(out)!r} is not empty; choose another -o or pass --overwrite")
    parent = out.resolve().parent
    if parent.exists() and not os.access(parent, os.W_OK):
        raise PfsegError(f"cannot write into {str(parent)!r}; choose another -o")


@functools.cache
def _umask() -> int:
    # reading the umask means setting it: done once, not at every output (another thread could create a file
    # in between)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def umasked(mode: int) -> int:
    """``mode`` less the process's umask: what ``mkdir``/``open`` would give, where ``tempfile`` gives 0700/0600."""
    return mode & ~_umask()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def remove_stale_partials(out: Path):
    """Remove the temporary folders of earlier runs into ``out`` whose process is gone (killed, crashed).

    Each temporary folder carries its process id (``.NAME.partial-PID-*``);
    one of a live process (a run going on now) is left alone.
    """
    parent = Path(out).resolve().parent
    if not parent.is_dir():
        return
    for tmp in parent.glob(f".{Path(out).name}.partial-*"):
        pid = tmp.name[len(f".{Path(out).name}.partial-") :].split("-", 1)[0]
        if tmp.is_dir() and pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def atomic_output_dir(out: Path, overwrite: bool, keep=()):
    """Yield a temporary folder beside ``out``; on success it replaces ``out``, on any failure it is removed.

    Only the final rename makes the output visible, so an interrupted run
    never leaves a folder that looks complete. ``keep`` as for
    :func:`check_output_dir`.
    """
    out = Path(out)
    check_output_dir(out, overwrite, keep)
    out.resolve().parent.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-", dir=out.resolve().parent))
    tmp.chmod(umasked(0o777))  # the output is for collaborators too, as a plain mkdir would make it
    try:
        yield tmp
        if out.exists():
            trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.resolve().parent))
            os.replace(out, trash / "old")
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_masks(folder: Path, masks, folder_name="masks", binary=True):
    """``folder/<folder_name>/NNNN.png``: 0/255 masks, or 0-255 maps with ``binary=False``."""
    from skimage import io as skio

    (folder / folder_name).mkdir()
    for t, m in enumerate(masks):
        img = (np.asarray(m, bool) * 255).astype(np.uint8) if binary else np.asarray(m, np.uint8)
        skio.imsave(folder / folder_name / f"{t:04d}.png", img, check_contrast=False)


def write_mask_volume(folder: Path, masks: np.ndarray, geometry: Geometry) -> str | None:
    """``mask.<ext>`` on the input grid, 0/1 uint8; returns its name, None for frame inputs."""
    if not geometry.is_volume:
        return None
    name = "mask" + (geometry.mask_ext or ".mha")
    sitk.WriteImage(geometry.mask_image(masks), str(folder / name), useCompression=True)
    return name


def frame_polygons(mask, n_points=0):
    """Outlines of one mask as row/column polygons resampled to equal arclength."""
    polys = []
    for p in mask_polygons(mask):
        n = n_points or max(8, int(round(closed_length(p))))
        polys.append(resample_closed(p, n))
    return polys


def frame_contours(t: int, mask, geometry: Geometry, n_points=0) -> dict:
    """One frame's entry of ``contours.json``: its outlines in pixels and, for volumes, in world coordinates."""
    polys = []
    for p in frame_polygons(mask, n_points):
        entry = {"points": np.round(p, 3).tolist()}
        phys = geometry.physical_points(t, p)
        if phys is not None:
            entry["physical"] = np.round(phys, 4).tolist()
        polys.append(entry)
    return {"index": t, "polygons": polys}


CONTOUR_COORDINATES = "pixel (row, column); physical (x, y, z) in the input's world frame for volumes"


def write_contours(path: Path, masks, geometry: Geometry, n_points=0):
    """``contours.json``: ``{"schema_version", "coordinates", "frames": [frame_contours(t, ...) ...]}`` as
    ``json.dump(indent=1)`` writes it, a frame at a time, without holding every frame's points as Python
    floats at once (about 40 MB for 200 frames of a radius-80 object)."""
    head = {"schema_version": CONTOURS_SCHEMA_VERSION, "coordinates": CONTOUR_COORDINATES}
    with open(path, "w", encoding="utf-8") as f:
        # the document's own layout (json.dump, indent 1): the head's keys, then the frames one level down
        f.write(json.dumps(head, indent=1)[:-2] + ',\n "frames": [')
        for t, m in enumerate(masks):
            text = json.dumps(frame_contours(t, m, geometry, n_points), indent=1, allow_nan=False)
            f.write(("," if t else "") + "\n" + "\n".join("  " + line for line in text.splitlines()))
        f.write("\n ]\n}\n" if len(masks) else "]\n}\n")


def write_json(path: Path, doc: dict):
    """``doc`` as indented JSON, streamed to the file (a long sequence's contours would be a string of 100s of MB)."""
    with open(path, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1, allow_nan=False)
        f.write("\n")
