"""Real anatomy with truth not made from its own intensities: AAL structures on the Colin27 T1.

The AAL atlas was drawn by anatomists on this same single-subject brain, so
its labels are independent truth for the T1's slices (``sample_data/atlas/``,
made by ``sample_data/make_sample_data.py``).  Each structure is sliced along
two axes; a case holds the slices where the structure covers at least
``MIN_TRUTH_PX`` pixels, and the key frame (the one outline a user draws) is
the slice where it is largest, tracked both ways.  The Colin27 lateral
ventricles (semi-automatic reference masks, tracked from their first slice as
in ``make bench``) are kept as their own case.

A second brain, the MNI ICBM152 2009a template (``sample_data/mni152/``: 152
other subjects averaged, other scanners), gives the cases of
:func:`other_brain_case_names`: its lateral ventricles axially and coronally
and the whole brain on axial slices to the top of the head, their truth
from the template's tissue maps.  They are kept apart from
:func:`real_case_names` so that the robust benchmark's real rows (and its
cache of baselines) stay as they were measured.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"
STRUCTURES = (
    "putamen_l",
    "putamen_r",
    "caudate_l",
    "caudate_r",
    "thalamus_l",
    "thalamus_r",
    "hippocampus_l",
    "hippocampus_r",
)
AXES = {"z": "axial", "y": "coronal"}  # pfseg's --axis: z = the first axis of SimpleITK's (z, y, x) array
# the third axis: the same structures as other sequences (bench-interp's development cases, not bench-robust's)
SAGITTAL = {"x": "sagittal"}
ALL_AXES = AXES | SAGITTAL
# AAL structures no benchmark was developed on (sample_data/atlas_held_out/), each sliced along all three axes
HELD_OUT_STRUCTURES = ("amygdala_l", "amygdala_r", "pallidum_l", "pallidum_r", "parahippocampal_l", "parahippocampal_r")
MIN_TRUTH_PX = 20


@dataclass
class RealCase:
    """Frames (T, M, N) in [0, 1] as pfseg reads them, truth (T, M, N) bool, key frames {index: mask}."""

    name: str
    frames: np.ndarray
    truth: np.ndarray
    keys: dict


def _truth_frames(path: Path, axis: str) -> np.ndarray:
    import SimpleITK as sitk

    from pfseg.io.volumes import volume_frames

    return volume_frames(sitk.ReadImage(str(path)), axis, path.name)[0] > 0


def atlas_case(structure: str, axis: str) -> RealCase:
    from pfseg.io.readers import read_sequence

    folder = SAMPLE / ("atlas_held_out" if structure in HELD_OUT_STRUCTURES else "atlas")
    frames = np.asarray(read_sequence(folder / f"{structure}.nii.gz", axis=axis).frames)
    truth = _truth_frames(folder / f"{structure}_truth.nii.gz", axis)
    keep = np.flatnonzero(truth.sum(axis=(1, 2)) >= MIN_TRUTH_PX)
    lo, hi = int(keep.min()), int(keep.max()) + 1
    frames, truth = frames[lo:hi], truth[lo:hi]
    key = int(np.argmax(truth.sum(axis=(1, 2))))
    return RealCase(f"{structure}_{ALL_AXES[axis]}", frames, truth, {key: truth[key]})


def ventricles_case() -> RealCase:
    from pfseg.io.readers import read_sequence

    frames = np.asarray(read_sequence(SAMPLE / "colin27_ventricles.nii.gz").frames)
    truth = _truth_frames(SAMPLE / "colin27_ventricles_reference.nii.gz", "z")
    return RealCase("ventricles_axial", frames, truth, {0: truth[0]})


def real_case_names() -> list:
    return ["ventricles_axial"] + [f"{s}_{AXES[a]}" for s in STRUCTURES for a in AXES]


OTHER_BRAIN = {"mni_ventricles_axial": ("ventricles", "z"), "mni_ventricles_coronal": ("ventricles", "y")}
OTHER_BRAIN["mni_brain_axial"] = ("brain", "z")
OTHER_BRAIN_SAGITTAL = {"mni_ventricles_sagittal": ("ventricles", "x")}


def other_brain_case_names() -> list:
    return list(OTHER_BRAIN)


def sagittal_case_names() -> list:
    """The structures of :func:`real_case_names` and the MNI ventricles sliced sagittally."""
    return [f"{s}_{label}" for s in STRUCTURES for label in SAGITTAL.values()] + list(OTHER_BRAIN_SAGITTAL)


def held_out_case_names() -> list:
    """AAL structures no benchmark was developed on, along every axis: only reported, never tuned on."""
    return [f"{s}_{label}" for s in HELD_OUT_STRUCTURES for label in ALL_AXES.values()]


def other_brain_case(name: str) -> RealCase:
    from pfseg.io.readers import read_sequence

    stem, axis = (OTHER_BRAIN | OTHER_BRAIN_SAGITTAL)[name]
    frames = np.asarray(read_sequence(SAMPLE / "mni152" / f"{stem}.nii.gz", axis=axis).frames)
    truth = _truth_frames(SAMPLE / "mni152" / f"{stem}_truth.nii.gz", axis)
    keep = np.flatnonzero(truth.sum(axis=(1, 2)) >= MIN_TRUTH_PX)
    frames, truth = frames[keep.min() : keep.max() + 1], truth[keep.min() : keep.max() + 1]
    key = int(np.argmax(truth.sum(axis=(1, 2))))
    return RealCase(name, frames, truth, {key: truth[key]})


def real_case(name: str) -> RealCase:
    if name == "ventricles_axial":
        return ventricles_case()
    if name in OTHER_BRAIN or name in OTHER_BRAIN_SAGITTAL:
        return other_brain_case(name)
    for s in (*STRUCTURES, *HELD_OUT_STRUCTURES):
        for a, label in ALL_AXES.items():
            if name == f"{s}_{label}":
                return atlas_case(s, a)
    names = real_case_names() + other_brain_case_names() + sagittal_case_names() + held_out_case_names()
    raise ValueError(f"unknown real case {name!r}; expected one of {', '.join(names)}")
