"""Challenge sequences of the kinds PF-MT is meant for (docs/method.md), each with truth masks.

(a) low contrast with a large non-affine change of shape every frame;
(b) a static object of intermediate intensity overlapping the object's path;
(c) every second frame an outlier (a spurious blob attached, a hole, heavy noise);
(d) a bar occluding the object as it moves past;
(e) a look-alike object moving nearby, touching it;
(f) affine / viewpoint change (rotation, anisotropic scaling) in low contrast.

Frames are float in [0, 1]; the truth is the whole object, occluded parts included.
Two real MRI cases from sample_data/ follow them (``REAL``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SHAPE = (128, 128)
N_FRAMES = 20


def star(shape, r0, c0, radius, harmonics=(), angle=0.0, scale=(1.0, 1.0)):
    """Mask of r <= radius * (1 + sum a cos(k theta + p)) after rotation and anisotropic scaling."""
    rr, cc = np.mgrid[: shape[0], : shape[1]].astype(float)
    y, x = rr - r0, cc - c0
    ca, sa = np.cos(angle), np.sin(angle)
    u = (ca * x + sa * y) / scale[1]
    w = (-sa * x + ca * y) / scale[0]
    theta = np.arctan2(w, u)
    bound = np.ones_like(theta)
    for k, a, p in harmonics:
        bound += a * np.cos(k * theta + p)
    return np.hypot(u, w) <= radius * bound


def _render(truth, fg, bg, noise, rng, extra=None):
    img = np.where(truth, fg, bg).astype(float)
    if extra is not None:
        img = extra(img)
    return np.clip(img + rng.normal(0, noise, img.shape), 0, 1)


def low_contrast_deformation(rng):
    frames, truth = [], []
    phases = rng.uniform(0, 2 * np.pi, 3)
    for t in range(N_FRAMES):
        harm = [
            (2, 0.22 * np.sin(0.45 * t + phases[0]), 0.3 * t),
            (3, 0.15 * np.sin(0.6 * t + phases[1]), phases[2] - 0.2 * t),
            (4, 0.08 * np.cos(0.7 * t), 0.0),
        ]
        m = star(SHAPE, 64 + 6 * np.sin(0.2 * t), 60 + 0.8 * t, 26, harm)
        truth.append(m)
        frames.append(_render(m, 0.52, 0.40, 0.08, rng))
    return np.stack(frames), np.stack(truth)


def overlapping_clutter(rng):
    frames, truth = [], []
    clutter = star(SHAPE, 64, 66, 17)
    for t in range(N_FRAMES):
        m = star(SHAPE, 62, 22 + 4.2 * t, 15, [(2, 0.08, 0.1 * t)])
        truth.append(m)

        def add_clutter(img, m=m):
            img = img.copy()
            img[clutter & ~m] = 0.55
            img[clutter & m] = 0.70
            return img

        frames.append(_render(m, 0.8, 0.2, 0.06, rng, add_clutter))
    return np.stack(frames), np.stack(truth)


def outlier_frames(rng):
    frames, truth = [], []
    for t in range(N_FRAMES):
        r0, c0 = 60 + 0.6 * t, 50 + 1.2 * t
        m = star(SHAPE, r0, c0, 20, [(3, 0.12, 0.15 * t)])
        truth.append(m)
        kind = (t // 2) % 3 if t % 2 else -1
        if kind == 0:  # a spurious bright blob attached to the object
            blob = star(SHAPE, r0 - 10, c0 + 27, 12)
            frames.append(_render(m, 0.75, 0.25, 0.06, rng, lambda img, blob=blob: np.where(blob, 0.75, img)))
        elif kind == 1:  # a hole of background intensity
            hole = star(SHAPE, r0 + 3, c0 - 2, 10)
            frames.append(_render(m, 0.75, 0.25, 0.06, rng, lambda img, hole=hole: np.where(hole, 0.25, img)))
        elif kind == 2:  # heavy noise
            frames.append(_render(m, 0.75, 0.25, 0.30, rng))
        else:
            frames.append(_render(m, 0.75, 0.25, 0.06, rng))
    return np.stack(frames), np.stack(truth)


def occluding_bar(rng):
    frames, truth = [], []
    for t in range(N_FRAMES):
        m = star(SHAPE, 64, 24 + 4.0 * t, 16, [(2, 0.1, 0.0)])
        truth.append(m)

        def occlude(img):
            img = img.copy()
            img[:, 58:70] = 0.05  # a dark vertical bar, darker than both regions
            return img

        frames.append(_render(m, 0.75, 0.35, 0.06, rng, occlude))
    return np.stack(frames), np.stack(truth)


def lookalike_neighbour(rng):
    frames, truth = [], []
    for t in range(N_FRAMES):
        m = star(SHAPE, 60, 44, 17, [(2, 0.12 * np.sin(0.3 * t), 0.0)])
        # the look-alike passes by from the right, touching the object in the middle frames
        other = star(SHAPE, 62 + 26 * np.cos(np.pi * t / (N_FRAMES - 1)), 78, 14)
        truth.append(m)
        frames.append(_render(m, 0.75, 0.25, 0.06, rng, lambda img, other=other: np.where(other, 0.75, img)))
    return np.stack(frames), np.stack(truth)


def affine_low_contrast(rng):
    frames, truth = [], []
    for t in range(N_FRAMES):
        m = star(
            SHAPE,
            64 + 0.5 * t,
            62 + 0.7 * t,
            20,
            [(3, 0.12, 0.0)],
            angle=0.09 * t,
            scale=(1.0 + 0.035 * t, 1.3 - 0.02 * t),
        )
        truth.append(m)
        frames.append(_render(m, 0.55, 0.42, 0.08, rng))
    return np.stack(frames), np.stack(truth)


CHALLENGES = {
    "a_low_contrast_deform": low_contrast_deformation,
    "b_overlapping_clutter": overlapping_clutter,
    "c_outlier_frames": outlier_frames,
    "d_occluding_bar": occluding_bar,
    "e_lookalike_neighbour": lookalike_neighbour,
    "f_affine_low_contrast": affine_low_contrast,
}


SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def _real(volume, truth):
    """A sample volume read as pfseg reads it (robust percentiles), with its truth masks."""
    import SimpleITK as sitk

    from pfseg.io.readers import read_sequence

    frames = np.asarray(read_sequence(SAMPLE / volume).frames, dtype=np.float64)
    return frames, sitk.GetArrayFromImage(sitk.ReadImage(str(SAMPLE / truth))) > 0


REAL = {
    # reference masks made semi-automatically by thresholding (sample_data/README.md)
    "mri_ventricles": lambda rng: _real("colin27_ventricles.nii.gz", "colin27_ventricles_reference.nii.gz"),
    # the AAL atlas label, drawn by anatomists on the same brain: truth not made from these intensities
    "mri_putamen": lambda rng: _real("colin27_putamen.nii.gz", "colin27_putamen_truth.nii.gz"),
}

CASES = {**CHALLENGES, **REAL}


def make(name, seed=0):
    """Frames (T, M, N) in [0, 1] and truth masks (T, M, N) of one case."""
    return CASES[name](np.random.default_rng(seed))
