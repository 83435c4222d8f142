import numpy as np
import pytest

from pfseg.levelset import Flow, edge_map, energy, evolve, kernels, sdf_from_mask, sdf_from_polygons
from pfseg.levelset.energy import potential_scale, region_stats

from ..helpers import dice, disk
from . import reference as ref


def noisy_blob(shape=(64, 64), noise=0.15, seed=0):
    rng = np.random.default_rng(seed)
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    ang = np.arctan2(rr - 32, cc - 30)
    truth = np.hypot(rr - 32, cc - 30) <= 16 * (1 + 0.2 * np.cos(3 * ang))
    return np.clip(0.25 + 0.5 * truth + rng.normal(0, noise, shape), 0, 1), truth


@pytest.mark.parametrize("potential", ["squared", "lorentzian", "leclerc", "truncated"])
@pytest.mark.parametrize("stats", ["band", "window", "global"])
def test_region_flow_segments_noisy_blob(potential, stats):
    image, truth = noisy_blob()
    # band statistics only see pixels near the contour, so they need a start near the boundary
    radius = 14 if stats == "band" else 7
    phi0 = sdf_from_mask(disk(image.shape, 33, 31, radius))
    phi = evolve(phi0, image, Flow(potential=potential, stats=stats), 150)
    assert dice(phi < 0, truth) >= 0.95


@pytest.mark.parametrize("stats", ["window", "global"])
def test_region_flow_segments_disk_from_larger_start(stats):
    # a band 6 px wide around a start 8 px too large sees only background: window and global see the disk
    shape = (50, 50)
    truth = disk(shape, 24, 26, 10)
    image = 0.1 + 0.8 * truth
    phi = evolve(sdf_from_mask(disk(shape, 25, 25, 18)), image, Flow(stats=stats), 120)
    assert dice(phi < 0, truth) >= 0.97


def test_fixed_means_flow():
    image, truth = noisy_blob(seed=3)
    flow = Flow(stats="fixed", fixed_means=(0.75, 0.25))
    phi = evolve(sdf_from_mask(disk(image.shape, 33, 31, 7)), image, flow, 150)
    assert dice(phi < 0, truth) >= 0.95


def test_edge_flow_with_balloon_segments_disk():
    shape = (60, 60)
    truth = disk(shape, 30, 28, 15)
    rng = np.random.default_rng(4)
    image = np.clip(0.2 + 0.6 * truth + rng.normal(0, 0.03, shape), 0, 1)
    flow = Flow(w_region=0, w_edge=1, mu=0, balloon=0.5, edge_lambda=0.1)
    phi = evolve(sdf_from_mask(disk(shape, 30, 28, 6)), image, flow, 250)
    assert dice(phi < 0, truth) >= 0.95


def test_mixed_flow_segments_blob():
    image, truth = noisy_blob(noise=0.08, seed=5)
    flow = Flow(w_region=0.7, w_edge=0.3, edge_lambda=0.1)
    phi = evolve(sdf_from_mask(disk(image.shape, 33, 31, 14)), image, flow, 150)
    assert dice(phi < 0, truth) >= 0.95


def test_truncated_potential_ignores_an_occluder():
    """Pixels that fit neither region exert no force: a black bar does not cut the contour."""
    shape = (60, 60)
    truth = disk(shape, 30, 30, 16)
    image = 0.4 + 0.4 * truth
    image[27:33, 5:55] = 0.0  # darker than both regions
    start = sdf_from_mask(truth)
    robust = evolve(start, image, Flow(potential="truncated", stats="fixed", fixed_means=(0.8, 0.4)), 80) < 0
    squared = evolve(start, image, Flow(potential="squared", stats="fixed", fixed_means=(0.8, 0.4)), 80) < 0
    assert dice(robust, truth) > 0.97
    assert dice(squared, truth) < dice(robust, truth) - 0.02


def dense_reference_evolve(phi, image, flow, iterations, dt, reinit_every):
    """The same scheme on every pixel, reinitialised with a full distance transform."""
    phi = sdf_from_mask(phi < 0)
    done = 0
    while done < iterations:
        c_in, c_out, spread = region_stats(image, phi, flow)
        scale, norm = potential_scale(flow, c_in, c_out, spread)
        for _ in range(min(reinit_every, iterations - done)):
            v = ref.speed(
                phi,
                image,
                np.zeros_like(phi),
                0,
                0,
                c_in,
                c_out,
                flow.potential,
                scale,
                norm,
                flow.w_region,
                0.0,
                flow.mu,
                0.0,
            )
            phi = phi + dt * v
            done += 1
        phi = sdf_from_mask(phi < 0)
    return phi


@pytest.mark.parametrize("shape_id", [0, 1, 2])
def test_narrow_band_matches_dense_reference(shape_id):
    shape = (56, 56)
    rr, cc = np.mgrid[:56, :56]
    truths = [
        disk(shape, 28, 27, 14),
        (np.abs(rr - 28) < 12) & (np.abs(cc - 28) < 16),
        disk(shape, 20, 20, 9) | disk(shape, 34, 34, 11),
    ]
    truth = truths[shape_id]
    rng = np.random.default_rng(shape_id)
    image = np.clip(0.3 + 0.4 * truth + rng.normal(0, 0.05, shape), 0, 1)
    start = sdf_from_mask(disk(shape, 28, 28, 12))
    flow = Flow(stats="global", potential="squared", mu=0.2)
    band = evolve(start, image, flow, 30, band_width=4.0, dt=0.4, reinit_every=5) < 0
    dense = dense_reference_evolve(start, image, flow, 30, 0.4, 5) < 0
    # same zero level within a pixel: the masks differ only on a one-pixel rim of each other
    from scipy import ndimage

    assert (band ^ dense).sum() <= 0.05 * dense.sum()
    assert not (band & ~ndimage.binary_dilation(dense)).any()
    assert not (dense & ~ndimage.binary_dilation(band)).any()


def test_energy_lower_at_truth_than_at_shifted_contour():
    image, truth = noisy_blob(seed=7)
    flow = Flow(stats="band")
    at_truth = energy(image, sdf_from_mask(truth), flow)["total"]
    shifted = energy(image, sdf_from_mask(np.roll(truth, 5, axis=1)), flow)["total"]
    assert at_truth < shifted


def test_energy_parts_and_length_of_circle():
    shape = (60, 60)
    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    phi = sdf_from_polygons([np.column_stack([30 + 12 * np.sin(t), 30 + 12 * np.cos(t)])], shape)
    image = np.zeros(shape)
    e = energy(image, phi, Flow(w_region=1, w_edge=1, mu=0.5))
    assert e["length"] == pytest.approx(2 * np.pi * 12, rel=0.01)
    assert e["total"] == pytest.approx(e["region"] + 0.5 * e["length"] + e["edge"])
    g = edge_map(image, 1.0, 0.05)[0]
    assert e["edge"] == pytest.approx(e["length"] * g.mean(), rel=1e-6)  # g == 1 on a flat image


def test_evolve_validates_inputs():
    with pytest.raises(ValueError, match="same shape"):
        evolve(np.zeros((5, 5)), np.zeros((5, 6)), Flow(), 3)
    with pytest.raises(ValueError, match="dt"):
        evolve(np.zeros((5, 5)), np.zeros((5, 5)), Flow(), 3, dt=2.0)


def test_flow_validates():
    with pytest.raises(ValueError, match="potential"):
        Flow(potential="cauchy")
    with pytest.raises(ValueError, match="fixed_means"):
        Flow(stats="fixed")


def test_potential_codes_cover_potentials():
    assert set(kernels.POTENTIAL_CODES) == {"squared", "lorentzian", "leclerc", "truncated"}


def test_fixed_means_evolution_in_one_call_equals_the_step_by_step_loop():
    """evolve() runs fixed-means flows as one compiled call; it must do exactly what the loop does."""
    from pfseg.levelset import reinitialise

    image, truth = noisy_blob(seed=3)
    flow = Flow(stats="fixed", fixed_means=(0.7, 0.3), fixed_spread=0.1, potential="truncated", mu=0.2)
    start = reinitialise(sdf_from_mask(disk(image.shape, 30, 30, 10)), 7.0)
    anchor = reinitialise(sdf_from_mask(disk(image.shape, 31, 30, 11)), 7.0)
    got = evolve(
        start,
        image,
        flow,
        23,
        band_width=4.0,
        dt=0.4,
        reinit_every=5,
        anchor=anchor,
        anchor_weight=0.02,
        reinit_start=False,
    )
    scale, norm = potential_scale(flow, 0.7, 0.3, 0.1)
    phi, done, empty = start.copy(), 0, np.zeros((1, 1))
    while done < 23:
        rows, cols = np.nonzero(np.abs(phi) < 4.0)
        steps = min(5, 23 - done)
        kernels.band_steps(
            phi,
            image,
            empty,
            empty,
            empty,
            rows.astype(np.int64),
            cols.astype(np.int64),
            0.7,
            0.3,
            kernels.TRUNCATED,
            scale,
            norm,
            1.0,
            0.0,
            0.2,
            0.0,
            anchor,
            0.02,
            np.zeros((1, 1), dtype=np.uint8),
            0.4,
            7.0,
            steps,
        )
        done += steps
        phi = reinitialise(phi, 7.0)
    np.testing.assert_array_equal(got, phi)
    assert dice(got < 0, truth) > dice(start < 0, truth) + 0.05  # and it moved towards the blob


def test_band_of_matches_nonzero():
    phi = sdf_from_mask(disk((30, 33), 15, 16, 8))
    rows, cols = kernels.band_of(phi, 3.0)
    want_r, want_c = np.nonzero(np.abs(phi) < 3.0)
    np.testing.assert_array_equal(rows, want_r)
    np.testing.assert_array_equal(cols, want_c)


@pytest.mark.parametrize("stats", ["fixed", "band"])
def test_settling_stops_where_the_chunked_loop_does(stats):
    """settle_share: the one-call evolution stops at the first quiet segment, as separate 5-step calls would."""
    from pfseg.levelset import reinitialise

    image, truth = noisy_blob(seed=3)
    kw = dict(potential="truncated", mu=0.2)
    flow = Flow(stats="fixed", fixed_means=(0.7, 0.3), fixed_spread=0.1, **kw) if stats == "fixed" else Flow(**kw)
    start = reinitialise(sdf_from_mask(disk(image.shape, 30, 30, 10)), 7.0)
    run = dict(band_width=4.0, dt=0.4, reinit_every=5, reinit_start=False)
    got, steps = evolve(start, image, flow, 400, settle_share=0.002, settle_min_px=2, return_steps=True, **run)
    assert 10 <= steps < 400 and steps % 5 == 0
    # the reference: 5 steps at a time, the sides compared between calls
    phi, done = start, 0
    while done < 400:
        nxt = evolve(phi, image, flow, 5, **run)
        done += 5
        changed = np.count_nonzero((nxt < 0) != (phi < 0))
        phi = nxt
        if changed < max(2, 0.002 * np.count_nonzero(phi < 0)):
            break
    assert done == steps
    assert dice(got < 0, phi < 0) > 0.995
    assert dice(got < 0, truth) > dice(start < 0, truth) + 0.05
    # without settling it runs every step; the sparse field refuses it
    assert evolve(start, image, flow, 30, return_steps=True, **run)[1] == 30
    with pytest.raises(ValueError, match="settle_share needs scheme='narrow'"):
        evolve(start, image, flow, 30, settle_share=0.01, scheme="sparse", **run)
