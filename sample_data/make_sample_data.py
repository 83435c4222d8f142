"""Rebuild the sample data shipped in sample_data/ (run once; the outputs are committed).

    python sample_data/make_sample_data.py /path/to/ch2.nii.gz /path/to/aal.nii.gz

``ch2.nii.gz`` is the Colin27 T1 template and ``aal.nii.gz`` the AAL atlas
on it, both in Debian's ``mricron-data`` package
(/usr/share/mricron/templates/; ``apt-get download
mricron-data && dpkg-deb -x mricron-data_*.deb x``).  The synthetic folder
needs nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import SimpleITK as sitk
from scipy import ndimage
from skimage import io

HERE = Path(__file__).resolve().parent
SLAB = (91, 103)  # axial slices (first index of SimpleITK's (z, y, x) array) around the lateral ventricles
WINDOW = (slice(75, 150), slice(50, 130))  # rows, columns that hold the lateral ventricles
CSF_BELOW = 60  # T1 intensity: CSF ~30, white matter ~110


def reference_masks(slab: np.ndarray) -> np.ndarray:
    """Ventricle masks by thresholding CSF in a window, each slice's components kept by overlap with the last."""
    refs = []
    prev = None
    for s in slab:
        win = np.zeros(s.shape, bool)
        win[WINDOW] = True
        lab, n = ndimage.label(ndimage.binary_opening(s < CSF_BELOW) & win)
        sizes = np.bincount(lab.ravel())
        if prev is None:
            ids = [i for i in range(1, n + 1) if sizes[i] > 100]
        else:
            ids = [i for i in range(1, n + 1) if (prev & (lab == i)).sum() > 20]
        m = ndimage.binary_fill_holes(np.isin(lab, ids))
        refs.append(m)
        prev = m
    return np.stack(refs)


def colin27(ch2: Path):
    img = sitk.ReadImage(str(ch2))
    slab = img[:, :, SLAB[0]:SLAB[1]]  # SimpleITK indexes (x, y, z); keeps the geometry of the slab
    sitk.WriteImage(slab, str(HERE / "colin27_ventricles.nii.gz"), useCompression=True)
    arr = sitk.GetArrayFromImage(slab).astype(float)
    refs = reference_masks(arr)
    io.imsave(HERE / "colin27_ventricles_init.png", (refs[0] * 255).astype(np.uint8), check_contrast=False)
    ref_img = sitk.GetImageFromArray(refs.astype(np.uint8))
    ref_img.CopyInformation(slab)
    sitk.WriteImage(ref_img, str(HERE / "colin27_ventricles_reference.nii.gz"), useCompression=True)


PUTAMEN_SLAB = (64, 86)  # axial slices holding the left putamen
PUTAMEN_LABEL = 73  # Putamen_L in aal.nii.txt
PUTAMEN_WINDOW = ((28, 108), (86, 166))  # x (columns) and y (rows) ranges in ITK index order, around x 55-82, y 104-147


def colin27_putamen(ch2: Path, aal: Path):
    """A cropped slab through the left putamen with the AAL atlas label as truth.

    The AAL atlas was drawn by anatomists on this same single-subject brain
    (the MNI single subject, Colin27), so the truth does not come from the
    intensities pfseg segments.
    """
    img = sitk.ReadImage(str(ch2))
    labels = sitk.ReadImage(str(aal))
    (x0, x1), (y0, y1) = PUTAMEN_WINDOW
    z0, z1 = PUTAMEN_SLAB
    slab = img[x0:x1, y0:y1, z0:z1]
    truth = sitk.Cast(labels[x0:x1, y0:y1, z0:z1] == PUTAMEN_LABEL, sitk.sitkUInt8)
    truth.CopyInformation(slab)
    sitk.WriteImage(slab, str(HERE / "colin27_putamen.nii.gz"), useCompression=True)
    sitk.WriteImage(truth, str(HERE / "colin27_putamen_truth.nii.gz"), useCompression=True)
    first = sitk.GetArrayFromImage(truth)[0]
    io.imsave(HERE / "colin27_putamen_init.png", (first * 255).astype(np.uint8), check_contrast=False)


ATLAS_STRUCTURES = {  # AAL label: file name
    37: "hippocampus_l", 38: "hippocampus_r", 71: "caudate_l", 72: "caudate_r",
    73: "putamen_l", 74: "putamen_r", 77: "thalamus_l", 78: "thalamus_r",
}
ATLAS_MARGIN = 20  # voxels of the T1 kept around each structure's bounding box


def atlas_structures(ch2: Path, aal: Path):
    """Crops of the Colin27 T1 around each AAL structure, with the structure's label as truth.

    One crop per structure (its 3-D bounding box grown by ATLAS_MARGIN), so the
    benchmark can slice it along any axis; geometry kept.
    """
    img = sitk.ReadImage(str(ch2))
    labels = sitk.ReadImage(str(aal))
    arr = sitk.GetArrayFromImage(labels)  # (z, y, x)
    out = HERE / "atlas"
    out.mkdir(exist_ok=True)
    for label, name in ATLAS_STRUCTURES.items():
        idx = np.nonzero(arr == label)
        lo = [max(int(i.min()) - ATLAS_MARGIN, 0) for i in idx]
        hi = [min(int(i.max()) + ATLAS_MARGIN + 1, n) for i, n in zip(idx, arr.shape)]
        (z0, y0, x0), (z1, y1, x1) = lo, hi
        crop = img[x0:x1, y0:y1, z0:z1]  # SimpleITK indexes (x, y, z)
        truth = sitk.Cast(labels[x0:x1, y0:y1, z0:z1] == label, sitk.sitkUInt8)
        truth.CopyInformation(crop)
        sitk.WriteImage(crop, str(out / f"{name}.nii.gz"), useCompression=True)
        sitk.WriteImage(truth, str(out / f"{name}_truth.nii.gz"), useCompression=True)


VENTRICLE_NAMES = {1: "lateral_ventricle_left", 2: "lateral_ventricle_right"}


def ventricles_left_right():
    """The ventricles' reference masks as two labels: 1 the left lateral ventricle, 2 the right.

    Each slice's components are split by the side of the midline (x = 0 in
    the world frame; ITK's x grows to the subject's left) their centroid lies
    on; the septum keeps the two apart in every slice of the slab.
    """
    ref = sitk.ReadImage(str(HERE / "colin27_ventricles_reference.nii.gz"))
    arr = sitk.GetArrayFromImage(ref) > 0
    labels = np.zeros(arr.shape, np.uint8)
    for t, s in enumerate(arr):
        lab, n = ndimage.label(s)
        for i, (_, col) in enumerate(ndimage.center_of_mass(s, lab, range(1, n + 1)), 1):
            x = ref.TransformContinuousIndexToPhysicalPoint((float(col), 0.0, float(t)))[0]
            labels[t][lab == i] = 1 if x > 0 else 2
    out = sitk.GetImageFromArray(labels)
    out.CopyInformation(ref)
    sitk.WriteImage(out, str(HERE / "colin27_ventricles_lr_reference.nii.gz"), useCompression=True)
    io.imsave(HERE / "colin27_ventricles_lr_init.png", labels[0], check_contrast=False)
    _label_names(HERE / "colin27_ventricles_lr_labels.txt", VENTRICLE_NAMES)


def _label_names(path: Path, names: dict):
    path.write_text("".join(f"{v} {n}\n" for v, n in names.items()), encoding="utf-8")


BASAL_GANGLIA = {73: (1, "putamen_l"), 71: (2, "caudate_l"), 77: (3, "thalamus_l")}  # AAL label: (value, name)


def basal_ganglia_left(ch2: Path, aal: Path):
    """One crop holding the left putamen, caudate and thalamus, their AAL labels as one label volume (1, 2, 3)."""
    img = sitk.ReadImage(str(ch2))
    atlas = sitk.ReadImage(str(aal))
    arr = sitk.GetArrayFromImage(atlas)  # (z, y, x)
    idx = np.nonzero(np.isin(arr, list(BASAL_GANGLIA)))
    lo = [max(int(i.min()) - ATLAS_MARGIN, 0) for i in idx]
    hi = [min(int(i.max()) + ATLAS_MARGIN + 1, n) for i, n in zip(idx, arr.shape)]
    (z0, y0, x0), (z1, y1, x1) = lo, hi
    crop = img[x0:x1, y0:y1, z0:z1]  # SimpleITK indexes (x, y, z)
    sub = arr[z0:z1, y0:y1, x0:x1]
    labels = np.zeros(sub.shape, np.uint8)
    for aal_label, (value, _) in BASAL_GANGLIA.items():
        labels[sub == aal_label] = value
    truth = sitk.GetImageFromArray(labels)
    truth.CopyInformation(crop)
    out = HERE / "atlas"
    sitk.WriteImage(crop, str(out / "basal_ganglia_l.nii.gz"), useCompression=True)
    sitk.WriteImage(truth, str(out / "basal_ganglia_l_truth.nii.gz"), useCompression=True)
    _label_names(out / "basal_ganglia_l_labels.txt", {v: n for v, n in BASAL_GANGLIA.values()})


def synthetic(n_frames=10, size=64, seed=7):
    """A bright blob that moves and changes shape on a noisy background, with truth masks."""
    rng = np.random.default_rng(seed)
    out = HERE / "synthetic"
    (out / "frames").mkdir(parents=True, exist_ok=True)
    (out / "truth").mkdir(parents=True, exist_ok=True)
    rr, cc = np.mgrid[:size, :size]
    for t in range(n_frames):
        r0, c0 = 30 + 0.8 * t, 26 + 1.2 * t
        a, b = 12 + 0.5 * t, 10 - 0.3 * t
        ang = np.arctan2(rr - r0, cc - c0)
        radius = 1.0 + 0.12 * np.cos(3 * ang + 0.2 * t)
        truth = ((rr - r0) / a) ** 2 + ((cc - c0) / b) ** 2 <= radius**2
        frame = 0.25 + 0.5 * truth + rng.normal(0, 0.08, truth.shape)
        io.imsave(out / "frames" / f"{t}.png", (np.clip(frame, 0, 1) * 255).astype(np.uint8), check_contrast=False)
        io.imsave(out / "truth" / f"{t}.png", (truth * 255).astype(np.uint8), check_contrast=False)


if __name__ == "__main__":
    synthetic()
    if len(sys.argv) > 1:
        colin27(Path(sys.argv[1]))
    if len(sys.argv) > 2:
        colin27_putamen(Path(sys.argv[1]), Path(sys.argv[2]))
        atlas_structures(Path(sys.argv[1]), Path(sys.argv[2]))
        basal_ganglia_left(Path(sys.argv[1]), Path(sys.argv[2]))
    ventricles_left_right()
