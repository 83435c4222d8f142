"""Pixels the key frame did not show (an occluder) and the energy without them."""

import numpy as np

from pfseg.levelset import kernels, sdf_from_mask
from pfseg.levelset.energy import (
    EVIDENCE_SIGMA,
    UNEXPLAINED_REACH,
    Explained,
    Flow,
    energy,
    explained_range,
    neutralised,
    potential_scale,
    smoothed_stats,
    unexplained,
)

from ..helpers import disk

SHAPE = (60, 70)


def bar_scene(level, seed=0, noise=0.05):
    """A dark disk (0.3) on a mid background (0.5) with a vertical bar of ``level`` over columns 44-55."""
    rng = np.random.default_rng(seed)
    obj = disk(SHAPE, 30, 20, 8)
    clean = np.where(obj, 0.3, 0.5)
    clean[:, 44:56] = level
    return clean + rng.normal(0, noise, SHAPE), obj


def key_range(obj, noise=0.05, seed=9, **kwargs):
    """The explained range of the bar scene's key frame: the disk without the bar."""
    rng = np.random.default_rng(seed)
    return explained_range(np.where(obj, 0.3, 0.5) + rng.normal(0, noise, SHAPE), obj, **kwargs)


def test_an_occluder_beyond_both_means_is_unexplained_and_a_blurred_edge_is_not():
    for level in (0.8, 0.05):  # brighter than both, darker than both
        image, obj = bar_scene(level)
        found = unexplained(image, key_range(obj))
        assert found[:, 46:54].all()  # the bar's inside
        # and its edges (which smoothing pulls towards the neighbours) up to UNEXPLAINED_REACH beyond them
        assert found[:, 44].all() and found[:, 55].all()
        # (smoothing spreads the bar's edge by up to three smoothing widths, then the reach)
        assert not found[:, : 44 - int(UNEXPLAINED_REACH + 3 * EVIDENCE_SIGMA)].any()
    # an object's blurred boundary lies between the means: nothing is unexplained
    from scipy import ndimage

    obj = disk(SHAPE, 30, 35, 12)
    blurred = ndimage.gaussian_filter(np.where(obj, 0.8, 0.2), 2.0) + np.random.default_rng(1).normal(0, 0.05, SHAPE)
    assert not unexplained(blurred, explained_range(blurred, obj)).any()


def test_noise_alone_is_explained():
    obj = disk(SHAPE, 30, 30, 12)
    for seed in range(3):
        image = np.where(obj, 0.6, 0.4) + np.random.default_rng(seed).normal(0, 0.1, SHAPE)
        assert not unexplained(image, explained_range(image, obj)).any()


def test_what_the_key_frame_showed_around_the_region_is_explained():
    """Grey clutter against the outline and a bright background behind it: the background is no occluder."""
    rng = np.random.default_rng(4)
    obj = disk(SHAPE, 30, 30, 9)
    clean = np.full(SHAPE, 0.8)  # bright background
    clean[disk(SHAPE, 30, 38, 14)] = 0.55  # grey clutter the outline touches
    clean[obj] = 0.2
    key = clean + rng.normal(0, 0.04, SHAPE)
    c_in, c_out, _ = smoothed_stats(key, obj)
    assert c_out < 0.7  # the outside mean is the clutter's: the background lies well beyond it
    later = np.roll(clean, 3, axis=1) + rng.normal(0, 0.04, SHAPE)
    assert not unexplained(later, explained_range(key, obj)).any()


def test_only_past_the_outside_when_told():
    image, obj = bar_scene(0.05)  # the bar is past the inside (darker than the dark object)
    assert unexplained(image, key_range(obj)).any()
    assert not unexplained(image, key_range(obj, beyond_inside=False)).any()
    bright, _ = bar_scene(0.8)  # past the outside: found either way
    assert unexplained(bright, key_range(obj, beyond_inside=False))[:, 46:54].all()


def test_neutral_pixels_cost_the_same_inside_and_outside():
    image, obj = bar_scene(0.8)
    c_in, c_out, spread = smoothed_stats(image, obj)
    neutral, held = neutralised(image, c_in, c_out, key_range(obj))
    assert held.any() and np.all(neutral[held] == 0.5 * (c_in + c_out)) and np.array_equal(neutral[~held], image[~held])
    code = kernels.POTENTIAL_CODES["truncated"]
    for y in neutral[held][:5]:
        assert kernels.rho(y - c_in, code, 0.07) == kernels.rho(y - c_out, code, 0.07)
    nothing, none = neutralised(image, c_in, c_out, Explained(-np.inf, np.inf, 0.0))
    assert nothing is image and not none.any()


def test_energy_without_held_pixels_is_that_of_what_is_seen():
    image, obj = bar_scene(0.8)
    c_in, c_out, spread = smoothed_stats(image, obj)
    neutral, held = neutralised(image, c_in, c_out, key_range(obj))
    flow = Flow(stats="fixed", fixed_means=(c_in, c_out), fixed_spread=spread, mu=0.2)
    # a contour half under the bar
    phi = sdf_from_mask(disk(SHAPE, 30, 46, 9))
    full = energy(neutral, phi, flow)
    seen = energy(neutral, phi, flow, hold=held)
    assert seen["length"] < 0.75 * full["length"] and seen["region"] < full["region"]
    # by hand: the band's held pixels each cost rho(contrast / 2), the length counts only where not held
    scale, norm = potential_scale(flow, c_in, c_out, spread)
    n_held = int((held & (np.abs(phi) < flow.stats_band)).sum())
    per_pixel = kernels.rho(0.5 * abs(c_in - c_out), kernels.POTENTIAL_CODES[flow.potential], scale) / norm
    assert np.isclose(seen["region"], full["region"] - n_held * per_pixel)
    window = (0, SHAPE[0], 0, SHAPE[1])
    moved = sdf_from_mask(disk(SHAPE, 30, 48, 9))

    # on a whole window the held pixels are a constant: they change no comparison of the region term
    def region(level_set, **kw):
        return energy(neutral, level_set, flow, window=window, **kw)["region"]

    assert np.isclose(region(phi, hold=held) - region(moved, hold=held), region(phi) - region(moved))
