"""Random sequences of every challenge kind: each seed is a different sequence, every parameter drawn from a range.

The benchmark built on these (``benchmarks/robust.py``) must not be
overfittable: no kind has one fixed sequence, so a default that only fits one
sequence shows up as a low mean or a low 10th percentile over many seeds.

Every kind draws the common parameters from ``COMMON`` and adds what defines
it (``KINDS`` lists each kind's own ranges; where a kind's definition narrows
or widens a common range, its own range is the one in ``KINDS``).  The object
is star-shaped, ``r(theta, t) = R (1 + sum_k a_k(t) cos(k theta + p_k(t)))``,
moving with a smooth random velocity that turns slowly and reflects off the
frame's margins; frames are ``background +/- contrast`` inside, blurred, plus
Gaussian noise of std ``contrast / cnr``.  Truth is the whole object, occluded
or hidden parts included.

``make_sequence(kind, seed)`` is deterministic in (kind, seed); cached
baseline results are keyed by a hash of this code (``robust.code_hash``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

# the ranges every kind draws from unless its own entry in KINDS says otherwise
COMMON = {
    "height": (96, 320),
    "width": (96, 320),  # pixels, independently (frames need not be square)
    "n_frames": (15, 80),
    "radius": (8, 60),  # equivalent radius in pixels, at most 0.3 x the smaller side
    "cnr": (0.7, 4.0),  # contrast / noise std
    "blur": (0.0, 2.0),  # Gaussian blur std of the clean image, pixels
    "speed": (0.0, 0.3),  # translation per frame, in object radii
    "harmonics": (2, 8),  # deformation harmonics used (2-4 of them)
    "deform_rate": (0.0, 0.08),  # largest relative change of the radius per frame
}
MAX_RADIUS_SHARE = 0.3  # of the smaller frame side, so the object fits and can move

KINDS = {
    "a": {"title": "low contrast, large non-affine change", "cnr": (0.7, 1.5), "deform_rate": (0.04, 0.08)},
    "b": {
        "title": "clutter of intermediate intensity overlapping the path (static or moving)",
        "clutter_radius": (0.6, 1.5),
        "clutter_level": (0.3, 0.7),
        "clutter_count": (1, 2),
    },
    "c": {
        "title": "outlier frames, 1 in 2 to 1 in 5 (attached blob, hole, noise burst, intensity jump)",
        "period": (2, 5),
    },
    "d": {"title": "occluding bar 0.3-1.0 diameters wide, darker or brighter", "bar_width": (0.3, 1.0)},
    "e": {
        "title": "look-alike of the same intensity touching or overlapping for up to 5 frames",
        "contact_frames": (1, 5),
        "other_radius": (0.7, 1.2),
        "overlap": (0.0, 0.3),
    },
    "f": {"title": "affine / viewpoint change", "rotation_rate": (-0.08, 0.08), "scale_rate": (0.0, 0.04)},
    "g": {"title": "small object moving fast", "radius": (5, 12), "speed": (0.3, 0.8)},
    "h": {
        "title": "object that shrinks away, splits in two or appears from a thin sliver",
        "change": ("shrink", "split", "sliver"),
    },
    "i": {"title": "long sequence (drift would accumulate)", "n_frames": (150, 300)},
    "j": {
        "title": "illumination that changes: shade to light, flicker, a sweeping light spot, contrast reversal",
        "gain_range": (0.35, 1.6),  # shade -> light: the multiplicative field's extremes along the path
        "flicker": (0.0, 0.2),  # a global gain of 1 +- this, frame to frame
        "spot_gain": (0.3, 1.0),  # a light spot's peak added gain
    },
    "k": {
        "title": "real MRI with a bias field: the Colin27 ventricle slab times a smooth 3-D field",
        "bias_amplitude": (0.2, 0.6),  # peak-to-peak of the multiplicative field, as a share of its mean
        "n_frames": (12, 12),  # the slab's slices
    },
}


@dataclass
class Sequence:
    """One generated sequence: frames (T, M, N) float, truth (T, M, N) bool, and what was drawn."""

    kind: str
    seed: int
    frames: np.ndarray
    truth: np.ndarray
    params: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.kind}{self.seed}"


def _draw(rng, kind, key, integer=False):
    lo, hi = KINDS[kind].get(key, COMMON.get(key))
    return int(rng.integers(lo, hi + 1)) if integer else float(rng.uniform(lo, hi))


@dataclass
class Scene:
    """The common draws of one sequence."""

    shape: tuple
    n_frames: int
    radius: float
    background: float
    contrast: float  # signed: the object is brighter (> 0) or darker (< 0)
    noise: float
    blur: float
    speed: float  # pixels per frame
    harmonics: list  # [(k, amplitude, omega, phase, phase_rate)]

    def radius_factor(self, theta, t):
        bound = np.ones_like(theta)
        for k, amp, omega, phase, phase_rate in self.harmonics:
            bound += amp * np.sin(omega * t + phase) * np.cos(k * theta + phase_rate * t)
        return bound


def draw_scene(rng, kind) -> Scene:
    h, w = _draw(rng, kind, "height", True), _draw(rng, kind, "width", True)
    n_frames = _draw(rng, kind, "n_frames", True)
    lo, hi = KINDS[kind].get("radius", COMMON["radius"])
    radius = float(rng.uniform(lo, max(lo, min(hi, MAX_RADIUS_SHARE * min(h, w)))))
    cnr = _draw(rng, kind, "cnr")
    contrast = float(rng.uniform(0.1, 0.3)) * (1 if rng.random() < 0.5 else -1)
    n_harm = int(rng.integers(2, 5))
    ks = rng.choice(np.arange(COMMON["harmonics"][0], COMMON["harmonics"][1] + 1), n_harm, replace=False)
    amps = rng.uniform(0.3, 1.0, n_harm)
    amps *= rng.uniform(0.15, 0.4) / amps.sum()  # total amplitude below 0.4: the radius stays positive
    rate = _draw(rng, kind, "deform_rate")
    # each harmonic's share of the per-frame change: sum_k a_k (omega_k + k |phase rate_k|) <= rate
    shares = rng.dirichlet(np.ones(n_harm))
    harmonics = []
    for k, a, s in zip(ks, amps, shares):
        budget = rate * s / a
        omega = budget * rng.uniform(0.3, 1.0)
        phase_rate = (budget - omega) / k * rng.choice([-1, 1])
        harmonics.append((int(k), float(a), float(omega), float(rng.uniform(0, 2 * np.pi)), float(phase_rate)))
    speed = _draw(rng, kind, "speed") * radius
    return Scene(
        (h, w),
        n_frames,
        radius,
        float(rng.uniform(0.3, 0.7)),
        contrast,
        abs(contrast) / cnr,
        _draw(rng, kind, "blur"),
        speed,
        harmonics,
    )


def path(rng, scene, margin):
    """(T, 2) centres: a smooth random walk of constant speed, reflected off the frame less ``margin``."""
    h, w = scene.shape
    lo = np.array([margin, margin], float)
    hi = np.array([h - 1 - margin, w - 1 - margin], float)
    hi = np.maximum(hi, lo + 1)
    pos = rng.uniform(lo, hi)
    heading = rng.uniform(0, 2 * np.pi)
    out = []
    for _ in range(scene.n_frames):
        out.append(pos.copy())
        heading += rng.normal(0, 0.15)
        step = scene.speed * np.array([np.sin(heading), np.cos(heading)])
        pos = pos + step
        for d in range(2):  # reflect off the margins
            if pos[d] < lo[d] or pos[d] > hi[d]:
                pos[d] = np.clip(2 * np.clip(pos[d], lo[d], hi[d]) - pos[d], lo[d], hi[d])
                heading = np.arctan2(*(step * (1 - 2 * (np.arange(2) == d))))
    return np.array(out)


def star_mask(shape, centre, radius, bound_fn, angle=0.0, scale=(1.0, 1.0)):
    """Pixels with r <= radius * bound_fn(theta), in object coordinates turned by ``angle`` and scaled."""
    rr, cc = np.mgrid[: shape[0], : shape[1]].astype(float)
    y, x = rr - centre[0], cc - centre[1]
    ca, sa = np.cos(angle), np.sin(angle)
    u = (ca * x + sa * y) / scale[1]
    v = (-sa * x + ca * y) / scale[0]
    return np.hypot(u, v) <= radius * bound_fn(np.arctan2(v, u))


def disk(shape, centre, radius):
    rr, cc = np.ogrid[: shape[0], : shape[1]]
    return (rr - centre[0]) ** 2 + (cc - centre[1]) ** 2 <= radius**2


def render(scene, rng, levels, noise_scale=1.0):
    """A frame from a clean image of intensity levels (background already in), blurred, plus noise."""
    clean = ndimage.gaussian_filter(levels, scene.blur) if scene.blur > 0.05 else levels
    return clean + rng.normal(0.0, scene.noise * noise_scale, levels.shape)


def object_masks(scene, centres, angle=None, scale=None):
    out = []
    for t, c in enumerate(centres):
        a = 0.0 if angle is None else angle[t]
        s = (1.0, 1.0) if scale is None else scale[t]
        out.append(star_mask(scene.shape, c, scene.radius, lambda th, t=t: scene.radius_factor(th, t), a, s))
    return np.array(out)


def plain_frames(scene, rng, truth):
    return np.array([render(scene, rng, scene.background + scene.contrast * m) for m in truth])
