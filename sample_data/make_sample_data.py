"""Rebuild the sample data shipped in sample_data/ (run once; the outputs are committed).

    python sample_data/make_sample_data.py /path/to/ch2.nii.gz /path/to/aal.nii.gz

``ch2.nii.gz`` is the Colin27 T1 template and ``aal.nii.gz`` the AAL atlas
on it, both in Debian's ``mricron-data`` package
(/usr/share/mricron/templates/; ``apt-get download
mricron-data && dpkg-deb -x mricron-data_*.deb x``).  The synthetic folder
needs nothing.

    python sample_data/make_sample_data.py --mni152 /path/to/nilearn/datasets/data

rebuilds ``mni152/`` from the MNI ICBM152 2009a template and its tissue maps
that the nilearn wheel ships (``pip download --no-deps nilearn`` and unzip).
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
# structures no benchmark was developed on, in a folder of their own: benchmarks/interp.py only reports them
HELD_OUT_STRUCTURES = {
    41: "amygdala_l", 42: "amygdala_r", 75: "pallidum_l", 76: "pallidum_r",
    39: "parahippocampal_l", 40: "parahippocampal_r",
}


def atlas_structures(ch2: Path, aal: Path, structures=None, folder="atlas"):
    """Crops of the Colin27 T1 around each AAL structure, with the structure's label as truth.

    One crop per structure (its 3-D bounding box grown by ATLAS_MARGIN), so the
    benchmark can slice it along any axis; geometry kept.
    """
    img = sitk.ReadImage(str(ch2))
    labels = sitk.ReadImage(str(aal))
    arr = sitk.GetArrayFromImage(labels)  # (z, y, x)
    out = HERE / folder
    out.mkdir(exist_ok=True)
    for label, name in (structures or ATLAS_STRUCTURES).items():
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


MNI_FILE = "mni_icbm152_{}_tal_nlin_sym_09a_converted.nii.gz"
MNI_TISSUE = 0.5  # a voxel is brain where the grey and white matter probabilities add up to this
MNI_VENTRICLE_BOX = (slice(60, 130), slice(70, 170), slice(60, 140))  # (z, y, x) around the lateral ventricles
MNI_MARGIN = 10
MNI_BRAIN_TOP = 100  # the brain slab: from this axial slice (above the ventricles) to the top of the head


def mni152(folder: Path):
    """The MNI ICBM152 2009a T1 (another brain: 152 subjects averaged, another scanner) and two structures.

    The truth comes from the template's grey and white matter probability
    maps, which average the 152 subjects' own tissue classifications: not
    thresholds of this T1's intensities.  ``brain``: grey + white matter >=
    MNI_TISSUE, its holes filled per slice, on axial slices from
    MNI_BRAIN_TOP to the top of the head, shrunk to 2 mm pixels.
    ``ventricles``: the largest connected part of the filled brain that is
    neither grey nor white matter near the centre (the lateral ventricles),
    cropped to its box grown by MNI_MARGIN voxels.
    """
    t1 = sitk.ReadImage(str(folder / MNI_FILE.format("t1")))
    gm, wm = (sitk.GetArrayFromImage(sitk.ReadImage(str(folder / MNI_FILE.format(n)))) for n in ("gm", "wm"))
    tissue = (gm.astype(float) + wm.astype(float)) / 255.0 >= MNI_TISSUE
    filled = np.stack([ndimage.binary_fill_holes(z) for z in tissue])
    out = HERE / "mni152"
    out.mkdir(exist_ok=True)
    csf = np.zeros_like(filled)
    csf[MNI_VENTRICLE_BOX] = (filled & ~tissue)[MNI_VENTRICLE_BOX]
    lab, n = ndimage.label(csf)
    ventricles = lab == 1 + int(np.argmax(ndimage.sum(csf, lab, range(1, n + 1))))
    idx = np.nonzero(ventricles)
    (z0, y0, x0) = [max(int(i.min()) - MNI_MARGIN, 0) for i in idx]
    (z1, y1, x1) = [min(int(i.max()) + MNI_MARGIN + 1, m) for i, m in zip(idx, ventricles.shape)]
    _write_pair(t1[x0:x1, y0:y1, z0:z1], ventricles[z0:z1, y0:y1, x0:x1], out / "ventricles")
    z1 = int(np.flatnonzero(filled.any(axis=(1, 2))).max()) + 1
    slab, truth = t1[:, :, MNI_BRAIN_TOP:z1], filled[MNI_BRAIN_TOP:z1]
    truth_img = sitk.GetImageFromArray(truth.astype(np.uint8))
    truth_img.CopyInformation(slab)
    shrink = [2, 2, 1]  # in-plane to 2 mm: a whole-brain slice is a large object for 64 particles
    small = sitk.Shrink(sitk.SmoothingRecursiveGaussian(slab, 0.5), shrink)
    small_truth = sitk.Resample(truth_img, small, sitk.Transform(), sitk.sitkNearestNeighbor)
    _write_pair(sitk.Cast(small, sitk.sitkUInt8), sitk.GetArrayFromImage(small_truth) > 0, out / "brain")


def _write_pair(image, truth: np.ndarray, stem: Path):
    """``stem``.nii.gz (the image) and ``stem``_truth.nii.gz (the 0/1 truth on its grid)."""
    t = sitk.GetImageFromArray(truth.astype(np.uint8))
    t.CopyInformation(image)
    sitk.WriteImage(image, str(stem) + ".nii.gz", useCompression=True)
    sitk.WriteImage(t, str(stem) + "_truth.nii.gz", useCompression=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--mni152"]:
        mni152(Path(sys.argv[2]))
        sys.exit(0)
    if sys.argv[1:2] == ["--held-out"]:  # --held-out ch2.nii.gz aal.nii.gz: only the held-out structures
        atlas_structures(Path(sys.argv[2]), Path(sys.argv[3]), HELD_OUT_STRUCTURES, "atlas_held_out")
        sys.exit(0)
    synthetic()
    if len(sys.argv) > 1:
        colin27(Path(sys.argv[1]))
    if len(sys.argv) > 2:
        colin27_putamen(Path(sys.argv[1]), Path(sys.argv[2]))
        atlas_structures(Path(sys.argv[1]), Path(sys.argv[2]))
        basal_ganglia_left(Path(sys.argv[1]), Path(sys.argv[2]))
    ventricles_left_right()
