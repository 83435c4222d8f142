"""Readers of pfseg's own outputs, for ``pfseg smooth`` and ``pfseg sysid`` on a folder.

``pfseg run`` hands these things from stage to stage in memory; a stage
run on its own rebuilds them from the files another one wrote.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from ..errors import PfsegError
from ..labels import MAX_LABELS, ONE_OBJECT, ROOT_FOLDER, Label
from ..smc import ParticleHistory
from .readers import IMAGE_EXTS, file_ext, read_image_folder
from .writers import REPORT_SCHEMA_VERSION

# sysid needs this many frames at least
MIN_SYSID_FRAMES = 3


def read_report(folder: Path, wanted: str = "track") -> dict:
    """The root ``report.json`` of a track or smooth output, as this pfseg writes it (version 1 upgraded).

    ``wanted`` names what the command takes (``"track"``, or ``"track or smooth"``) for the error that
    says what to give instead. An object's own output inside a labelled one (``labels/<value>_<name>/``,
    whose report names its ``label``) reads as that one object at its root.
    """
    path = Path(folder) / "report.json"
    if not Path(folder).is_dir() or not path.is_file():
        raise PfsegError(
            f"{str(folder)!r} is not a pfseg {wanted} output (no report.json); give the folder `pfseg track -o` wrote"
        )
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise PfsegError(f"{str(path)!r} is not valid JSON ({exc}); give the folder `pfseg track -o` wrote") from None
    if not isinstance(report, dict):
        raise PfsegError(f"{str(path)!r} is not a pfseg report; give the folder `pfseg track -o` wrote")
    version = report.get("schema_version", 1)
    if not isinstance(version, int) or version > REPORT_SCHEMA_VERSION:
        raise PfsegError(
            f"{str(path)!r} has report schema_version {version!r}, newer than this pfseg reads "
            f"({REPORT_SCHEMA_VERSION}); upgrade pfseg"
        )
    report = upgraded(report) if version < 2 else report
    if "labels" not in report and isinstance(report.get("label"), dict):
        # one object's own output inside a labelled one (labels/<value>_<name>/): that object, at its root
        report = {**report, "labels": [{**report["label"], "folder": ROOT_FOLDER}]}
    _check_labels(path, report.get("labels"))
    return report


def _check_labels(path: Path, labels) -> None:
    """A PfsegError unless ``labels`` lists objects as pfseg writes them (value, name, colour, a folder inside)."""

    def fine(e) -> bool:
        folder = Path(str(e.get("folder", ROOT_FOLDER)))
        colour = e.get("colour")
        return (
            isinstance(e.get("value"), int) and isinstance(e.get("name"), str)
            and isinstance(colour, list) and len(colour) == 3 and all(isinstance(c, int) for c in colour)
            and not folder.is_absolute() and ".." not in folder.parts
        )  # fmt: skip

    if not isinstance(labels, list) or not labels or not all(isinstance(e, dict) and fine(e) for e in labels):
        raise PfsegError(
            f"{str(path)!r}: its labels are not a list of objects as pfseg writes them (value, name, colour, "
            "folder); give the folder `pfseg track -o` wrote, or track again"
        )


def upgraded(report: dict) -> dict:
    """A version-1 report in version 2's shape: its objects in ``labels``, a labelled one's frames' areas summed."""
    report = dict(report)
    if not report.get("labels"):
        if not isinstance(report.get("label"), dict):  # an object's own report in a labelled output names it
            report["labels"] = [{**ONE_OBJECT.as_dict(), "folder": ROOT_FOLDER}]
        return report
    frames = []
    for f in report.get("frames", []):
        by_label = f.get("area_px")
        if isinstance(by_label, dict):
            f = {**f, "area_px": sum(a or 0 for a in by_label.values()), "area_px_by_label": by_label}
        frames.append(f)
    report["frames"] = frames
    return report


def object_folders(folder: Path, report: dict) -> list[tuple[Label, Path]]:
    """Each object of an output and the folder holding its own outputs: the root for one, ``labels/*`` for several.

    A PfsegError names an object folder that is missing.
    """
    out = []
    for entry in report["labels"]:
        label = Label(int(entry["value"]), str(entry["name"]), tuple(entry["colour"]))
        where = Path(folder) / entry.get("folder", label.folder)
        if not (where / "report.json").is_file():
            raise PfsegError(f"{str(where)!r} is missing: the output is incomplete; track again")
        out.append((label, where))
    return out


def read_track_report(track_out: Path):
    """(report, particle history) of a ``pfseg track`` output folder, or a PfsegError saying what is wrong."""
    report_path = track_out / "report.json"
    if not track_out.is_dir() or not report_path.is_file():
        raise PfsegError(
            f"{str(track_out)!r} is not a pfseg track output (no report.json); give the folder `pfseg track -o` wrote"
        )
    try:
        report = json.loads(report_path.read_text(encoding="utf-8"))
        particles = (report.get("outputs") or {}).get("particles")
        method = report["method"]
    except ValueError as exc:
        raise PfsegError(
            f"{str(report_path)!r} is not valid JSON ({exc}); give the folder `pfseg track -o` wrote"
        ) from None
    except (KeyError, AttributeError):
        raise PfsegError(
            f"{str(report_path)!r} is not a pfseg track report (it names no tracking method); "
            "give the folder `pfseg track -o` wrote"
        ) from None
    if report.get("stage", "track") != "track":
        raise PfsegError(f"{str(track_out)!r} is a {report['stage']} output; smooth the track output it came from")
    if not particles:
        raise PfsegError(
            f"{str(track_out)!r} holds no particle history: it was tracked with {method!r}; "
            "track with a particle method (deform_pfmt, affine_pfmt, condensation) to smooth"
        )
    if not (track_out / particles).is_file():
        raise PfsegError(
            f"{str(track_out / particles)!r} is missing (the track's particles, which smoothing reads); "
            "put it back or track again"
        )
    try:
        history = ParticleHistory.load(track_out / particles)
    except (PermissionError, IsADirectoryError) as exc:
        raise PfsegError(f"cannot read {str(track_out / particles)!r}: {exc.strerror}") from None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise PfsegError(
            f"cannot read {str(track_out / particles)!r}: not a pfseg particle file ({type(exc).__name__}); track again"
        ) from None
    if not history.model.get("keys"):
        raise PfsegError(
            f"{str(track_out / particles)!r} holds no transition model (written by an older pfseg); track again to smooth"
        )
    return report, history


def tracked_masks(track_out: Path, n_frames: int, shape) -> np.ndarray:
    """The (n_frames, *shape) masks a track output's ``masks/`` holds; a PfsegError names a missing one."""
    from skimage import io as skio

    masks = np.zeros((n_frames, *shape), dtype=bool)
    for t in range(n_frames):
        path = track_out / "masks" / f"{t:04d}.png"
        if not path.is_file():
            raise PfsegError(f"{str(path)!r} is missing: the track output is incomplete; track again")
        masks[t] = skio.imread(path) > 0
    return masks


# a mask image holds 0 and one value, a label image up to MAX_LABELS more; beyond that it is a grey-level image
MAX_MASK_VALUES = MAX_LABELS + 1


def read_mask_folder(source: Path):
    """Masks of a track/smooth output (its masks/) or of a folder of mask images, and what was read.

    Read by the input reader's own folder reader (:func:`~pfseg.io.readers.read_image_folder`):
    any non-zero pixel is inside.
    """
    if not source.is_dir():
        raise PfsegError(f"{str(source)!r} is not a folder: give a track or smooth output, or a folder of masks")
    if (source / "report.json").is_file():
        if not (source / "masks").is_dir():
            raise PfsegError(f"{str(source)!r} has a report.json but no masks/ folder; give the whole track output")
        folder = source / "masks"
    else:
        folder = source
    n = sum(1 for f in folder.iterdir() if f.is_file() and file_ext(f) in IMAGE_EXTS)
    if n < MIN_SYSID_FRAMES:
        raise PfsegError(f"{str(folder)!r} holds {n} mask image(s); sysid needs at least {MIN_SYSID_FRAMES} frames")
    frames, _ = read_image_folder(folder)
    _check_masks(folder, frames)
    kind = "track output" if folder != source else "mask folder"
    return frames > 0, {"path": str(source), "kind": kind, "frames": n}


def _check_masks(folder: Path, frames: np.ndarray) -> None:
    """Refuse grey-level images (more values than a label image has) and frames whose mask fills the image."""
    for t, frame in enumerate(frames):
        values = np.unique(frame)
        if len(values) > MAX_MASK_VALUES:
            raise PfsegError(
                f"{str(folder)!r}: frame {t} holds {len(values)} grey levels: an image, not a mask (0 outside, "
                "non-zero inside); give a track output or a folder of mask images"
            )
        if values[0] > 0:
            raise PfsegError(
                f"{str(folder)!r}: frame {t}'s mask fills the whole image (no pixel is 0); a mask marks the "
                "region with non-zero pixels on a 0 background"
            )
