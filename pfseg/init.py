"""The first contour: ``--init`` specs turned into key-frame masks.

Specs: a mask image of the first frame, a label volume on the input's grid
(every labelled slice is a key frame), ``circle:X,Y,R``, ``box:X0,Y0,X1,Y1``
(X = column, Y = row, converted to rows/columns here, once) or ``auto``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import SimpleITK as sitk
from scipy import ndimage
from skimage.filters import threshold_isodata

from .errors import PfsegError
from .io.readers import AXES, IMAGE_EXTS, VOLUME_EXTS, Sequence, file_ext, read_mask_2d
from .io.volumes import read_sitk_image
from .labels import label_values
from .levelset import Flow, evolve, sdf_from_mask

INIT_KINDS = ("mask image", "label volume", "circle:X,Y,R", "box:X0,Y0,X1,Y1", "auto")


def parse_point(text: str | None, shape) -> tuple | None:
    """``X,Y`` (column, row) into a (row, column) inside ``shape``."""
    if text is None:
        return None
    nums = _numbers(text, 2, "--point", "X,Y")
    col, row = int(round(nums[0])), int(round(nums[1]))
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        raise PfsegError(f"--point {text}: outside the {shape[1]}x{shape[0]} (columns x rows) image")
    return row, col


def _numbers(text, count, what, form):
    parts = text.split(",")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        nums = []
    if len(nums) != count or not all(np.isfinite(nums)):
        raise PfsegError(f"{what} {text!r}: expected {count} numbers as {form}")
    return nums


def circle_mask(shape, col, row, radius):
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    return (rr - row) ** 2 + (cc - col) ** 2 <= radius**2


def _check_region(mask, spec, shape, min_area):
    area = int(mask.sum())
    if area == 0:
        raise PfsegError(f"--init {spec}: the region lies outside the {shape[1]}x{shape[0]} (columns x rows) image")
    if area < min_area:
        raise PfsegError(
            f"--init {spec}: the region covers {area} pixel(s) of the image; "
            f"it needs at least {min_area} (init.min_area)"
            + ("; if the mask's values are shades of one region, set init.labels: union" if "(value " in spec else "")
        )
    if mask.all():
        raise PfsegError(f"--init {spec}: the region covers the whole image; outline the object only")
    return mask


def _shape_spec(spec, shape, min_area):
    kind, _, args = spec.partition(":")
    if kind == "circle":
        x, y, r = _numbers(args, 3, "--init", "circle:X,Y,R")
        if r <= 0:
            raise PfsegError(f"--init {spec}: radius must be > 0")
        if not (0 <= x < shape[1] and 0 <= y < shape[0]):
            raise PfsegError(f"--init {spec}: centre outside the {shape[1]}x{shape[0]} (columns x rows) image")
        mask = circle_mask(shape, x, y, r)
    else:
        x0, y0, x1, y1 = _numbers(args, 4, "--init", "box:X0,Y0,X1,Y1")
        if x1 <= x0 or y1 <= y0:
            raise PfsegError(f"--init {spec}: need X0 < X1 and Y0 < Y1")
        mask = np.zeros(shape, dtype=bool)
        r0, r1 = int(np.ceil(max(y0, 0))), int(np.floor(min(y1, shape[0] - 1)))
        c0, c1 = int(np.ceil(max(x0, 0))), int(np.floor(min(x1, shape[1] - 1)))
        if r1 >= r0 and c1 >= c0:
            mask[r0 : r1 + 1, c0 : c1 + 1] = True
    return _check_region(mask, spec, shape, min_area)


def _mask_image(path: Path, shape, min_area, labels="each"):
    """``{value: {0: mask}}``: one object per non-zero value (``labels: each``) or every non-zero pixel (union)."""
    arr = np.nan_to_num(read_mask_2d(path, union=labels == "union"))
    if arr.shape != tuple(shape):
        raise PfsegError(
            f"--init {str(path)!r}: mask is {arr.shape[1]}x{arr.shape[0]} (columns x rows) but frames are "
            f"{shape[1]}x{shape[0]}; give a mask of the first frame's size"
        )
    if not (arr != 0).any():
        raise PfsegError(f"--init {str(path)!r}: mask is empty (all zero); non-zero pixels mark the inside")
    return {
        value: {0: _check_region(arr == value if value else arr != 0, _named(path, value), shape, min_area)}
        for value in _object_values(arr, str(path), labels)
    }


def _object_values(arr, where, labels):
    """The label values of the objects in ``arr``: its non-zero values, or (0,) for the union of them."""
    if labels == "union":
        return (0,)
    values = label_values(arr, f"--init {where!r}")
    return (0,) if len(values) == 1 else tuple(int(v) for v in values)


def _named(path, value, frame=None):
    where = [f"value {value}"] if value else []
    where += [f"frame {frame}"] if frame is not None else []
    return f"{path} ({', '.join(where)})" if where else str(path)


def _grid_mismatch(label_img, geometry):
    """Which of size, spacing, origin, direction differ between a label image and the input grid."""
    diffs = []
    if tuple(label_img.GetSize()) != tuple(geometry.size):
        return [f"size {label_img.GetSize()} vs {tuple(geometry.size)}"]
    for name, theirs, ours in (
        ("spacing", label_img.GetSpacing(), geometry.spacing),
        ("origin", label_img.GetOrigin(), geometry.origin),
        ("direction", label_img.GetDirection(), geometry.direction),
    ):
        if not np.allclose(theirs, ours, rtol=1e-4, atol=1e-4):
            diffs.append(f"{name} {tuple(round(v, 4) for v in theirs)} vs {tuple(round(v, 4) for v in ours)}")
    return diffs


def _label_volume(path: Path, sequence: Sequence, min_area, labels="each"):
    """``{value: {frame: mask}}``: every slice where an object is drawn is one of its key frames."""
    geometry = sequence.geometry
    img = read_sitk_image(path)
    if img.GetDimension() != 3:
        raise PfsegError(f"--init {str(path)!r}: a label volume must be 3-D, got {img.GetDimension()}-D")
    if geometry.is_volume:
        diffs = _grid_mismatch(img, geometry)
        if diffs:
            raise PfsegError(
                f"--init {str(path)!r}: label volume is not on the input's grid ({'; '.join(diffs)}); "
                "resample it onto the input"
            )
    arr = np.moveaxis(np.nan_to_num(sitk.GetArrayFromImage(img)), AXES[geometry.axis], 0)
    if arr.shape != sequence.frames.shape:
        raise PfsegError(
            f"--init {str(path)!r}: label volume gives {arr.shape[0]} frames of {arr.shape[1]}x{arr.shape[2]}, "
            f"input has {len(sequence)} of {sequence.frames.shape[1]}x{sequence.frames.shape[2]}"
        )
    if not (arr != 0).any():
        raise PfsegError(f"--init {str(path)!r}: label volume is empty (all zero)")
    objects = {}
    for value in _object_values(arr, str(path), labels):
        inside = arr == value if value else arr != 0
        objects[value] = {
            int(t): _check_region(inside[t], _named(path, value, int(t)), arr.shape[1:], min_area)
            for t in np.flatnonzero(inside.reshape(len(arr), -1).any(axis=1))
        }
    return objects


def auto_mask(frame, point=None, iterations=200, min_area=4):
    """Chan-Vese segmentation of a frame, keeping the component under ``point`` or the largest.

    The two-phase piecewise-constant fit starts from the isodata threshold
    (its minimiser without the length term), then a whole-frame level-set
    evolution with a length term smooths it.  The object phase is the one
    under ``point``; without a point, the phase that touches the image
    border least.
    """
    frame = np.asarray(frame, dtype=np.float64)
    start = frame > threshold_isodata(frame)
    phi = evolve(
        sdf_from_mask(start), frame, Flow(stats="global", potential="squared", mu=0.3), iterations, band_width=3.0
    )
    fg = phi < 0
    if point is not None:
        if not fg[point]:
            fg = ~fg
    else:
        border = np.concatenate([fg[0], fg[-1], fg[:, 0], fg[:, -1]])
        if border.mean() > 0.5:
            fg = ~fg
    labels, n = ndimage.label(fg)
    if n == 0:
        raise PfsegError("--init auto: found no region in the first frame; give --init circle:X,Y,R or a mask")
    if point is not None:
        keep = labels[point]
    else:
        keep = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    mask = ndimage.binary_fill_holes(labels == keep)
    return _check_region(mask, "auto", frame.shape, min_area)


SHAPE_SPECS = ("circle:", "box:")


def spec_path(spec) -> Path | None:
    """The file an ``--init`` spec names; None for ``auto``, ``circle:``, ``box:`` and no spec."""
    if not spec or str(spec) == "auto" or str(spec).startswith(SHAPE_SPECS):
        return None
    return Path(spec)


def initial_masks(spec: str, sequence: Sequence, point: str | None = None, auto_iterations=200, min_area=4) -> dict:
    """Key-frame masks ``{frame index: (M, N) bool}`` of one object: every non-zero pixel of the spec."""
    (keys,) = initial_objects(spec, sequence, point, auto_iterations, min_area, labels="union").values()
    return keys


def initial_objects(
    spec: str, sequence: Sequence, point: str | None = None, auto_iterations=200, min_area=4, labels="each"
) -> dict:
    """The objects an ``--init`` spec outlines: ``{label value: {frame index: (M, N) bool}}``.

    A mask image or label volume with several non-zero values holds one
    object per value (``labels: each``); every other spec, and a single
    value, is one object, under the key 0.
    """
    shape = sequence.frames.shape[1:]
    if point is not None and spec != "auto":
        raise PfsegError("--point only applies to --init auto")
    if spec == "auto":
        return {0: {0: auto_mask(sequence.frames[0], parse_point(point, shape), auto_iterations, min_area)}}
    if spec.startswith(SHAPE_SPECS):
        return {0: {0: _shape_spec(spec, shape, min_area)}}
    path = Path(spec)
    if path.exists():
        if path.is_dir():
            raise PfsegError(f"--init {spec!r} is a folder; give a mask image, a label volume, circle:, box: or auto")
        ext = file_ext(path)
        if ext in VOLUME_EXTS:
            return _label_volume(path, sequence, min_area, labels)
        if ext in IMAGE_EXTS:
            return _mask_image(path, shape, min_area, labels)
        raise PfsegError(
            f"--init {spec!r}: unknown file type {ext!r}; give a mask image ({', '.join(IMAGE_EXTS)}) "
            f"or a label volume ({', '.join(VOLUME_EXTS)})"
        )
    if ":" in spec and not spec.startswith(("/", ".")) and spec.split(":")[0].isalpha() and len(spec.split(":")[0]) > 1:
        raise PfsegError(f"--init {spec!r}: unknown kind {spec.split(':')[0]!r}; use one of {', '.join(INIT_KINDS)}")
    raise PfsegError(f"--init {spec!r}: no such file; use one of {', '.join(INIT_KINDS)}")


def several_objects(spec: str | None, labels: str = "each") -> bool:
    """Whether ``spec`` outlines several objects: a mask or label volume with several non-zero values.

    A cheap look at the file before a run picks its layout; anything wrong
    with it is left for :func:`initial_objects` to report.
    """
    if labels == "union" or not spec or not Path(spec).is_file():
        return False
    path = Path(spec)
    try:
        if file_ext(path) in VOLUME_EXTS:
            arr = sitk.GetArrayFromImage(read_sitk_image(path))  # a copy: a view would outlive its image
        elif file_ext(path) in IMAGE_EXTS:
            arr = read_mask_2d(path, union=False)
        else:
            return False
    except PfsegError:
        return False
    arr = np.nan_to_num(arr)
    return len(np.unique(arr[arr != 0])) > 1
