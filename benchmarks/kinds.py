"""The challenge kinds (a)-(i) of the robust benchmark, built on the common draws of ``generators``.

Each function takes a seeded generator and returns (frames, truth, params);
``make_sequence`` seeds it from (kind, seed), so every seed is a different,
reproducible sequence.  The ranges are in ``generators.KINDS``.
"""

from __future__ import annotations

import numpy as np

from .generators import KINDS, Sequence, _draw, disk, draw_scene, object_masks, path, plain_frames, render, star_mask

KIND_INDEX = {k: i for i, k in enumerate(KINDS)}


def _margin(scene, factor=1.5):
    return min(factor * scene.radius + 2, 0.45 * min(scene.shape))


def _plain(kind):
    """A kind made by its ranges alone (KINDS[kind]): a moving, deforming object and nothing else."""

    def generate(rng):
        scene = draw_scene(rng, kind)
        truth = object_masks(scene, path(rng, scene, _margin(scene)))
        return plain_frames(scene, rng, truth), truth, {}

    return generate


kind_a = _plain("a")  # low contrast, large non-affine change
kind_i = _plain("i")  # long sequences


def kind_b(rng):
    scene = draw_scene(rng, "b")
    centres = path(rng, scene, _margin(scene))
    truth = object_masks(scene, centres)
    n = _draw(rng, "b", "clutter_count", True)
    blobs = []
    for _ in range(n):
        t_on = int(
            rng.integers(int(0.3 * scene.n_frames), max(int(0.7 * scene.n_frames), int(0.3 * scene.n_frames) + 1))
        )
        centre = centres[t_on] + rng.normal(0, 0.3 * scene.radius, 2)
        radius = _draw(rng, "b", "clutter_radius") * scene.radius
        moving = rng.random() < 0.5
        vel = rng.normal(0, 0.5 * scene.speed + 0.3, 2) if moving else np.zeros(2)
        level = _draw(rng, "b", "clutter_level")
        on_top = rng.random() < 0.5  # the clutter in front of the object (their mix shows) or behind it
        blobs.append((centre, radius, vel, t_on, level, on_top))
    frames = []
    for t, m in enumerate(truth):
        img = scene.background + scene.contrast * m.astype(float)
        for centre, radius, vel, t_on, level, on_top in blobs:
            c = disk(scene.shape, centre + vel * (t - t_on), radius)
            inside = scene.background + level * scene.contrast
            if on_top:
                img = np.where(c & m, 0.5 * (img + inside), np.where(c, inside, img))
            else:
                img = np.where(c & ~m, inside, img)
        frames.append(render(scene, rng, img))
    return np.array(frames), truth, {"clutter": n, "moving": [bool(b[2].any()) for b in blobs]}


OUTLIERS = ("blob", "hole", "noise", "jump")


def kind_c(rng):
    scene = draw_scene(rng, "c")
    centres = path(rng, scene, _margin(scene, 2.5))
    truth = object_masks(scene, centres)
    period = _draw(rng, "c", "period", True)
    frames, kinds = [], []
    for t, m in enumerate(truth):
        img = scene.background + scene.contrast * m.astype(float)
        noise_scale = 1.0
        outlier = t % period == period - 1
        what = OUTLIERS[int(rng.integers(len(OUTLIERS)))] if outlier else None
        if what == "blob":  # a spurious blob of the object's intensity, attached to it
            ang = rng.uniform(0, 2 * np.pi)
            r = rng.uniform(0.4, 0.8) * scene.radius
            edge = centres[t] + (scene.radius * 0.9 + r * 0.8) * np.array([np.sin(ang), np.cos(ang)])
            img = np.where(disk(scene.shape, edge, r), scene.background + scene.contrast, img)
        elif what == "hole":  # background intensity inside the object
            c = centres[t] + rng.normal(0, 0.2 * scene.radius, 2)
            img = np.where(disk(scene.shape, c, rng.uniform(0.3, 0.6) * scene.radius), scene.background, img)
        elif what == "noise":
            noise_scale = rng.uniform(3.0, 5.0)
        frame = render(scene, rng, img, noise_scale)
        if what == "jump":  # the whole frame's gain and offset change
            frame = rng.uniform(0.6, 1.5) * frame + rng.uniform(-0.2, 0.2)
        frames.append(frame)
        kinds.append(what)
    return np.array(frames), truth, {"period": period, "outliers": kinds}


def kind_d(rng):
    scene = draw_scene(rng, "d")
    centres = path(rng, scene, _margin(scene))
    truth = object_masks(scene, centres)
    width = _draw(rng, "d", "bar_width") * 2 * scene.radius
    clear = 1.5 * scene.radius + width / 2 + 2  # the first frame (the one a user outlines) is clear of the bar
    lo, hi = scene.n_frames // 3, max(2 * scene.n_frames // 3, scene.n_frames // 3 + 1)
    normals = []
    for t in range(lo, hi):
        motion = centres[min(t + 1, scene.n_frames - 1)] - centres[max(t - 1, 0)]
        heading = np.arctan2(motion[0], motion[1]) if np.hypot(*motion) > 1e-6 else rng.uniform(0, np.pi)
        normal = heading + rng.normal(0, 0.35)  # the bar lies across the motion, give or take 20 degrees
        n = np.array([np.sin(normal), np.cos(normal)])
        normals.append((abs((centres[0] - centres[t]) @ n), t, n))
    far, mid, n = max(normals, key=lambda x: x[0])
    point = centres[mid]
    if far < clear:  # the object never gets far from its start: put the bar just clear of the first frame
        side = np.sign((centres[mid] - centres[0]) @ n) or 1.0
        point = centres[0] + side * clear * n
    rr, cc = np.mgrid[: scene.shape[0], : scene.shape[1]].astype(float)
    across = (rr - point[0]) * n[0] + (cc - point[1]) * n[1]
    bar = np.abs(across) <= width / 2
    levels = (scene.background, scene.background + scene.contrast)
    darker = rng.random() < 0.5
    level = (
        min(levels) - rng.uniform(0.5, 1.5) * abs(scene.contrast)
        if darker
        else max(levels) + rng.uniform(0.5, 1.5) * abs(scene.contrast)
    )
    frames = np.array([render(scene, rng, np.where(bar, level, scene.background + scene.contrast * m)) for m in truth])
    return frames, truth, {"bar_width": width, "darker": darker, "middle": mid}


def look_alike_pair(rng):
    """Kind (e)'s sequence with the look-alike's own masks: (frames, truth, look-alike masks, params)."""
    scene = draw_scene(rng, "e")
    r2 = _draw(rng, "e", "other_radius") * scene.radius
    centres = path(rng, scene, _margin(scene) + r2)
    truth = object_masks(scene, centres)
    length = _draw(rng, "e", "contact_frames", True)
    t0 = int(rng.integers(min(3, scene.n_frames - 1), max(scene.n_frames - length, 4)))
    contact = scene.radius + r2 - _draw(rng, "e", "overlap") * scene.radius
    ang = rng.uniform(0, 2 * np.pi)
    rel_speed = rng.uniform(0.2, 0.6) * scene.radius
    frames, others = [], []
    for t, m in enumerate(truth):
        away = max(t0 - t, t - (t0 + length - 1), 0)
        d = contact + rel_speed * away
        a = ang + 0.05 * (t - t0)
        other = disk(scene.shape, centres[t] + d * np.array([np.sin(a), np.cos(a)]), r2)
        others.append(other)
        frames.append(render(scene, rng, scene.background + scene.contrast * (m | other)))
    return np.array(frames), truth, np.array(others), {"contact": [t0, t0 + length - 1]}


def kind_e(rng):
    frames, truth, _, params = look_alike_pair(rng)
    return frames, truth, params


def kind_f(rng):
    scene = draw_scene(rng, "f")
    centres = path(rng, scene, _margin(scene, 2.0))
    rot = _draw(rng, "f", "rotation_rate")
    rate = _draw(rng, "f", "scale_rate")
    t = np.arange(scene.n_frames)
    omega = rng.uniform(0.05, 0.2, 2)
    phase = rng.uniform(0, 2 * np.pi, 2)
    # log-scales oscillate: per-frame relative change at most ``rate``, scales within about 0.6-1.6
    amp = np.minimum(rate / omega, 0.45)
    scales = np.exp(amp[None, :] * (np.sin(omega[None, :] * t[:, None] + phase) - np.sin(phase)))
    truth = object_masks(scene, centres, angle=rot * t, scale=[tuple(s) for s in scales])
    return plain_frames(scene, rng, truth), truth, {"rotation_rate": rot, "scale_rate": rate}


def kind_g(rng):  # small and fast: the ranges of KINDS["g"] do it
    scene = draw_scene(rng, "g")
    scene.speed = max(scene.speed, 1.5)
    truth = object_masks(scene, path(rng, scene, _margin(scene, 2.0)))
    return plain_frames(scene, rng, truth), truth, {}


def kind_h(rng):
    scene = draw_scene(rng, "h")
    change = KINDS["h"]["change"][int(rng.integers(3))]
    centres = path(rng, scene, _margin(scene, 2.2))
    T = scene.n_frames
    truth = []
    if change == "shrink":  # the radius falls to nothing over the last 30-60 % of the frames
        start = int(T * rng.uniform(0.3, 0.6))
        end = int(start + (T - start) * rng.uniform(0.6, 0.9))
        for t, c in enumerate(centres):
            f = 1.0 if t < start else max(0.0, 1 - (t - start) / max(end - start, 1))
            truth.append(
                star_mask(scene.shape, c, scene.radius * f, lambda th, t=t: scene.radius_factor(th, t))
                if f > 0
                else np.zeros(scene.shape, bool)
            )
    elif change == "split":  # two lobes joined by a neck that thins away, then drift apart
        lobe = scene.radius * rng.uniform(0.55, 0.7)
        ang = rng.uniform(0, np.pi)
        axis = np.array([np.sin(ang), np.cos(ang)])
        t_split = int(T * rng.uniform(0.3, 0.6))
        rr, cc = np.mgrid[: scene.shape[0], : scene.shape[1]].astype(float)
        for t, c in enumerate(centres):
            sep = lobe * (1.2 + 0.08 * max(0, t - t_split))
            a, b = c - sep * axis, c + sep * axis
            m = disk(scene.shape, a, lobe) | disk(scene.shape, b, lobe)
            neck = lobe * 0.6 * max(0.0, 1 - t / max(t_split, 1))
            along = (rr - c[0]) * axis[0] + (cc - c[1]) * axis[1]
            across = -(rr - c[0]) * axis[1] + (cc - c[1]) * axis[0]
            m |= (np.abs(along) <= sep) & (np.abs(across) <= neck)
            truth.append(m)
    else:  # a thin sliver (2-4 px across) that grows into the whole object over the first 30-50 % of frames
        grow = max(int(T * rng.uniform(0.3, 0.5)), 2)
        thin = rng.uniform(2.0, 4.0) / (2 * scene.radius)
        ang = rng.uniform(0, np.pi)
        for t, c in enumerate(centres):
            f = min(1.0, thin + (1 - thin) * t / grow)
            truth.append(
                star_mask(scene.shape, c, scene.radius, lambda th, t=t: scene.radius_factor(th, t), ang, (f, 1.0))
            )
    truth = np.array(truth)
    return plain_frames(scene, rng, truth), truth, {"change": change}


def kind_j(rng):
    """Illumination that changes along the path: one of four variants, drawn per seed.

    ``shade``: a multiplicative field across the frame from ``gain_range[0]``
    to ``gain_range[1]`` (the object moves through it); ``flicker``: a
    global gain of 1 +- ``flicker`` per frame; ``spot``: a Gaussian light
    spot sweeping past the object; ``reversal``: the object's contrast
    against its surroundings changes sign half way along the path (the
    background brightens past the object's level).
    """
    scene = draw_scene(rng, "j")
    centres = path(rng, scene, _margin(scene))
    truth = object_masks(scene, centres)
    variant = str(rng.choice(["shade", "flicker", "spot", "reversal"]))
    h, w = scene.shape
    rr, cc = np.mgrid[:h, :w].astype(float)
    angle = rng.uniform(0, 2 * np.pi)
    across = ((rr - h / 2) * np.sin(angle) + (cc - w / 2) * np.cos(angle)) / (0.5 * np.hypot(h, w))  # in [-1, 1]
    lo, hi = KINDS["j"]["gain_range"]
    flicker = _draw(rng, "j", "flicker")
    spot_gain = _draw(rng, "j", "spot_gain")
    frames = []
    for t, m in enumerate(truth):
        base = scene.background + scene.contrast * m.astype(float)
        if variant == "shade":
            gain = lo + (hi - lo) * 0.5 * (1 + across)
            img = base * gain
        elif variant == "flicker":
            img = base * (1 + flicker * rng.uniform(-1, 1))
        elif variant == "spot":
            u = t / max(scene.n_frames - 1, 1)
            sr, sc = (
                centres[0]
                + (centres[-1] - centres[0]) * u
                + 2 * scene.radius * np.array([np.sin(angle), np.cos(angle)])
            )
            img = base * (1 + spot_gain * np.exp(-((rr - sr) ** 2 + (cc - sc) ** 2) / (2 * (2 * scene.radius) ** 2)))
        else:  # reversal: the background level moves from below the object's to above it (or the reverse)
            u = t / max(scene.n_frames - 1, 1)
            obj = scene.background + scene.contrast
            bg = scene.background + 2 * scene.contrast * u
            img = np.where(m, obj, bg)
        frames.append(render(scene, rng, img))
    return np.array(frames), truth, {"variant": variant}


def kind_k(rng):
    """The Colin27 lateral-ventricle slab (12 slices, reference masks) under a random smooth 3-D bias field.

    The field multiplies the T1 intensities the way BrainWeb simulates
    intensity non-uniformity: 1 + a smooth function of (slice, row, column)
    (a random combination of the 3-D polynomials of degree <= 2 and one
    low-frequency cosine), scaled to span ``bias_amplitude`` peak to peak.
    The frames are then normalised as pfseg reads a volume.
    """
    import SimpleITK as sitk

    from pfseg.io.readers import normalise

    from .anatomy import SAMPLE

    raw = sitk.GetArrayFromImage(sitk.ReadImage(str(SAMPLE / "colin27_ventricles.nii.gz"))).astype(np.float64)
    truth = sitk.GetArrayFromImage(sitk.ReadImage(str(SAMPLE / "colin27_ventricles_reference.nii.gz"))) > 0
    z, y, x = (np.linspace(-1, 1, n) for n in raw.shape)
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    terms = [zz, yy, xx, zz * yy, zz * xx, yy * xx, zz**2, yy**2, xx**2]
    field = sum(rng.normal() * t for t in terms)
    k = rng.uniform(0.5, 1.5, 3)
    field = field + rng.normal() * np.cos(np.pi * (k[0] * zz + k[1] * yy + k[2] * xx) + rng.uniform(0, 2 * np.pi))
    amplitude = _draw(rng, "k", "bias_amplitude")
    field = 1.0 + amplitude * (field - field.mean()) / max(float(np.ptp(field)), 1e-12)
    frames, _ = normalise(raw * field)
    return frames, truth, {"bias_amplitude": amplitude}


GENERATORS = {
    "a": kind_a,
    "b": kind_b,
    "c": kind_c,
    "d": kind_d,
    "e": kind_e,
    "f": kind_f,
    "g": kind_g,
    "h": kind_h,
    "i": kind_i,
    "j": kind_j,
    "k": kind_k,
}


def make_sequence(kind: str, seed: int) -> Sequence:
    """The sequence of ``kind`` for ``seed``: a generator seeded from both, so kinds never share a sequence."""
    if kind not in GENERATORS:
        raise ValueError(f"unknown kind {kind!r}; expected one of {', '.join(GENERATORS)}")
    rng = np.random.default_rng([KIND_INDEX[kind], seed])
    frames, truth, params = GENERATORS[kind](rng)
    return Sequence(kind, seed, frames.astype(np.float32), truth.astype(bool), params)
