"""Every numba kernel against its plain-NumPy reference."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pfseg.levelset import kernels, sdf_from_polygons
from pfseg.levelset.energy import edge_map
from pfseg.levelset.sdf import contour_segments, sdf_from_mask

from ..helpers import disk
from . import reference as ref

POTENTIALS = list(kernels.POTENTIAL_CODES)
NO_HOLD = np.zeros((1, 1), dtype=np.uint8)  # a hold map of another shape than phi: held nowhere


@pytest.mark.parametrize("kind", POTENTIALS)
def test_rho_matches_reference(kind):
    s = np.linspace(-1.5, 1.5, 61)
    got = np.array([kernels.rho(v, kernels.POTENTIAL_CODES[kind], 0.3) for v in s])
    np.testing.assert_allclose(got, ref.rho(s, kind, 0.3), rtol=1e-12, atol=1e-14)


def star_polygon(n, r0, c0, radius, wobble, phase):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rad = radius * (1 + wobble * np.cos(3 * t + phase))
    return np.column_stack([r0 + rad * np.sin(t), c0 + rad * np.cos(t)])


@settings(max_examples=15, deadline=None)
@given(
    n=st.integers(3, 30),
    r0=st.floats(5, 20),
    c0=st.floats(5, 25),
    radius=st.floats(2, 10),
    wobble=st.floats(0, 0.5),
    phase=st.floats(0, 6.28),
)
def test_polygon_sdf_dense_matches_reference(n, r0, c0, radius, wobble, phase):
    poly = star_polygon(n, r0, c0, radius, wobble, phase)
    got = sdf_from_polygons([poly], (24, 30))
    want = ref.polygon_sdf([poly], (24, 30))
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_polygon_sdf_hole_by_even_odd_rule():
    outer = star_polygon(40, 15, 15, 10, 0, 0)
    inner = star_polygon(30, 15, 15, 4, 0, 0)
    got = sdf_from_polygons([outer, inner], (30, 30))
    np.testing.assert_allclose(got, ref.polygon_sdf([outer, inner], (30, 30)), atol=1e-9)
    assert got[15, 15] > 0 and got[15, 8] < 0


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10**6), width=st.floats(1.5, 6))
def test_band_distance_matches_reference(seed, width):
    rng = np.random.default_rng(seed)
    segs = np.column_stack(
        [rng.uniform(0, 20, (6, 1)), rng.uniform(0, 25, (6, 1)), rng.uniform(0, 20, (6, 1)), rng.uniform(0, 25, (6, 1))]
    )
    got = kernels.band_distance(np.ascontiguousarray(segs), 20, 25, width)
    np.testing.assert_allclose(got, ref.band_distance(segs, (20, 25), width), atol=1e-9)


@pytest.mark.parametrize("kind", POTENTIALS)
@pytest.mark.parametrize("weights", [(1.0, 0.0, 0.2, 0.0), (0.0, 1.0, 0.0, 0.3), (0.6, 0.4, 0.1, -0.2)])
def test_band_speed_matches_dense_reference(kind, weights):
    rng = np.random.default_rng(1)
    shape = (26, 31)
    image = np.clip(0.2 + 0.6 * disk(shape, 12, 14, 7) + rng.normal(0, 0.1, shape), 0, 1)
    phi = sdf_from_mask(disk(shape, 13, 15, 5)) + rng.normal(0, 0.05, shape)
    g, g_r, g_c = edge_map(image, 1.0, 0.1)
    w_region, w_edge, mu, balloon = weights
    rows, cols = (a.astype(np.int64) for a in np.nonzero(np.abs(phi) < 100))
    code = kernels.POTENTIAL_CODES[kind]
    anchor = phi + rng.normal(0, 0.5, shape)
    got = kernels.band_speed(
        phi,
        image,
        g,
        g_r,
        g_c,
        rows,
        cols,
        0.75,
        0.2,
        code,
        0.25,
        0.3,
        w_region,
        w_edge,
        mu,
        balloon,
        anchor,
        0.3,
        NO_HOLD,
    )
    want = ref.speed(phi, image, g, g_r, g_c, 0.75, 0.2, kind, 0.25, 0.3, w_region, w_edge, mu, balloon, anchor, 0.3)
    np.testing.assert_allclose(got, want[rows, cols], rtol=1e-9, atol=1e-12)
    # held pixels (no evidence there) move by the pull alone
    hold = (rng.random(shape) < 0.3).astype(np.uint8)
    got = kernels.band_speed(
        phi,
        image,
        g,
        g_r,
        g_c,
        rows,
        cols,
        0.75,
        0.2,
        code,
        0.25,
        0.3,
        w_region,
        w_edge,
        mu,
        balloon,
        anchor,
        0.3,
        hold,
    )
    want = ref.speed(
        phi,
        image,
        g,
        g_r,
        g_c,
        0.75,
        0.2,
        kind,
        0.25,
        0.3,
        w_region,
        w_edge,
        mu,
        balloon,
        anchor,
        0.3,
        hold=hold.astype(bool),
    )
    np.testing.assert_allclose(got, want[rows, cols], rtol=1e-9, atol=1e-12)


def test_apply_update_clamps_and_touches_only_the_band():
    phi = np.zeros((5, 6))
    rows = np.array([0, 2, 4], dtype=np.int64)
    cols = np.array([1, 3, 5], dtype=np.int64)
    kernels.apply_update(phi, rows, cols, np.array([1.0, -50.0, 50.0]), 0.5, 3.0)
    want = np.zeros((5, 6))
    want[0, 1], want[2, 3], want[4, 5] = 0.5, -3.0, 3.0
    np.testing.assert_array_equal(phi, want)


@pytest.mark.parametrize("kind", POTENTIALS)
def test_region_energy_matches_reference(kind):
    rng = np.random.default_rng(2)
    image = rng.uniform(0, 1, (20, 22))
    phi = sdf_from_mask(disk((20, 22), 10, 11, 6))
    got = kernels.region_energy(image, phi, 0.7, 0.3, kernels.POTENTIAL_CODES[kind], 0.2, 3.0)
    assert got == pytest.approx(ref.region_energy(image, phi, 0.7, 0.3, kind, 0.2, 3.0), rel=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_zero_segments_match_marching_squares_of_scikit_image(seed):
    from skimage import measure

    rng = np.random.default_rng(seed)
    phi = ndi_smooth(rng.normal(size=(18, 21)))
    segs = kernels.zero_segments(phi, 0.0)
    want = ref.zero_segments(phi, 0.0)

    def canon(a):
        return sorted(tuple(np.round(sorted([tuple(r[:2]), tuple(r[2:])]), 9).ravel()) for r in a)

    assert canon(segs) == canon(want)
    # and the same crossing points as scikit-image's marching squares (saddles may pair them otherwise)
    ends = np.round(np.vstack([segs[:, :2], segs[:, 2:]]), 9)
    points = np.round(np.vstack(measure.find_contours(phi, 0.0) or [np.empty((0, 2))]), 9)
    assert {tuple(p) for p in ends} == {tuple(p) for p in points}


def ndi_smooth(a):
    from scipy import ndimage

    return ndimage.gaussian_filter(a, 1.5)


def test_contour_segments_lie_on_the_zero_level():
    phi = sdf_from_mask(disk((30, 30), 15, 14, 8))
    segs = contour_segments(phi)
    from scipy import ndimage

    for pts in (segs[:, :2], segs[:, 2:]):
        vals = ndimage.map_coordinates(phi, pts.T, order=1)
        assert np.abs(vals).max() < 1e-9


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10**6), width=st.floats(1.5, 6))
def test_band_distance_values_matches_reference(seed, width):
    rng = np.random.default_rng(seed)
    segs = np.ascontiguousarray(rng.uniform(0, 20, (5, 4)))
    values = np.ascontiguousarray(rng.normal(size=(5, 2)))
    dist, val = kernels.band_distance_values(segs, values, 20, 22, width)
    want_d, want_v = ref.band_distance_values(segs, values, (20, 22), width)
    np.testing.assert_allclose(dist, want_d, atol=1e-9)
    # both visit the segments in the same order and keep the first of equal distances
    np.testing.assert_allclose(val, want_v, atol=1e-6)


@pytest.mark.parametrize("matrix, offset", [(((1, 0), (0, 1)), (0.3, -1.7)), (((0.9, 0.2), (-0.1, 1.1)), (2.0, -3.0))])
def test_warp_affine_matches_reference(matrix, offset):
    phi = sdf_from_mask(disk((30, 34), 15, 16, 8))
    got = kernels.warp_affine(
        phi, matrix[0][0], matrix[0][1], matrix[1][0], matrix[1][1], offset[0], offset[1], 6.0, 30, 34
    )
    want = ref.warp_affine(phi, matrix, offset, 6.0)
    np.testing.assert_allclose(got, want, atol=1e-9)
    # on a window of the grid: the window's origin folds into the offset
    origin = np.array([5.0, 7.0])
    off = np.asarray(matrix, float) @ origin + offset
    window = kernels.warp_affine(
        phi, matrix[0][0], matrix[0][1], matrix[1][0], matrix[1][1], off[0], off[1], 6.0, 10, 12
    )
    np.testing.assert_allclose(window, want[5:15, 7:19], atol=1e-9)


@pytest.mark.parametrize("kind", POTENTIALS)
def test_window_energy_matches_reference(kind):
    rng = np.random.default_rng(4)
    image = rng.uniform(0, 1, (20, 22))
    phi = sdf_from_mask(disk((20, 22), 10, 11, 6))
    got = kernels.window_energy(image, phi, 0.7, 0.3, kernels.POTENTIAL_CODES[kind], 0.2, 2, 17, 3, 20)
    assert got == pytest.approx(ref.window_energy(image, phi, 0.7, 0.3, kind, 0.2, (2, 17, 3, 20)), rel=1e-12)


def test_band_steps_equals_step_by_step_updates():
    rng = np.random.default_rng(8)
    shape = (30, 32)
    image = np.clip(0.2 + 0.6 * disk(shape, 14, 15, 8) + rng.normal(0, 0.1, shape), 0, 1)
    phi = sdf_from_mask(disk(shape, 15, 16, 6))
    rows, cols = (a.astype(np.int64) for a in np.nonzero(np.abs(phi) < 4))
    g = g_r = g_c = np.zeros((1, 1))
    anchor = phi.copy()
    hold = (rng.random(shape) < 0.2).astype(np.uint8)
    args = (0.8, 0.2, kernels.POTENTIAL_CODES["truncated"], 0.25, 0.36, 1.0, 0.0, 0.2, 0.0, anchor, 0.05, hold)
    by_steps = phi.copy()
    for _ in range(7):
        speed = kernels.band_speed(by_steps, image, g, g_r, g_c, rows, cols, *args)
        kernels.apply_update(by_steps, rows, cols, speed, 0.4, 5.0)
        kernels.fill_isolated(by_steps, rows, cols)
    at_once = phi.copy()
    kernels.band_steps(at_once, image, g, g_r, g_c, rows, cols, *args, 0.4, 5.0, 7)
    np.testing.assert_array_equal(at_once, by_steps)
    # and with the edge terms
    g, g_r, g_c = edge_map(image, 1.0, 0.1)
    args = (0.8, 0.2, kernels.POTENTIAL_CODES["lorentzian"], 0.25, 0.36, 0.7, 0.3, 0.2, 0.1, anchor, 0.05, NO_HOLD)
    by_steps, at_once = phi.copy(), phi.copy()
    for _ in range(7):
        speed = kernels.band_speed(by_steps, image, g, g_r, g_c, rows, cols, *args)
        kernels.apply_update(by_steps, rows, cols, speed, 0.4, 5.0)
        kernels.fill_isolated(by_steps, rows, cols)
    kernels.band_steps(at_once, image, g, g_r, g_c, rows, cols, *args, 0.4, 5.0, 7)
    np.testing.assert_array_equal(at_once, by_steps)


def test_fill_isolated_fills_one_pixel_islands_and_pinholes_only():
    phi = np.ones((8, 9))
    phi[2:5, 2:5] = -1.0  # a 3x3 region: no pixel of it is isolated
    phi[6, 7] = -0.3  # a one-pixel island
    phi[3, 3] = 0.2  # a pinhole in the region
    rows, cols = (a.astype(np.int64) for a in np.nonzero(np.ones_like(phi)))
    want = phi.copy()
    want[6, 7] = 1.0
    want[3, 3] = -1.0
    assert kernels.fill_isolated(phi, rows, cols) == 2
    np.testing.assert_array_equal(phi, want)


def _has_saddle(phi, level=0.0):
    high = phi >= level
    ul, ur, ll, lr = high[:-1, :-1], high[:-1, 1:], high[1:, :-1], high[1:, 1:]
    return bool(((ul == lr) & (ur == ll) & (ul != ur)).any())


def _canonical(contour):
    """A polyline as a tuple of rounded vertices; closed ones from their smallest vertex (the same cycle)."""
    pts = [tuple(p) for p in np.round(contour, 9)]
    if len(pts) > 1 and pts[0] == pts[-1]:
        ring = pts[:-1]
        k = ring.index(min(ring))
        pts = ring[k:] + ring[:k]
    return tuple(pts)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_zero_contours_match_scikit_image(seed):
    """Same polylines, same orientation (region below the level on the left) as find_contours."""
    from skimage import measure

    rng = np.random.default_rng(seed)
    phi = ndi_smooth(rng.normal(size=(22, 27)))
    assume(not _has_saddle(phi))  # the two saddle rules may pair corners differently; elsewhere they agree
    points, starts, closed = kernels.zero_contours(phi, 0.0)
    got = sorted(_canonical(points[a:b]) for a, b in zip(starts[:-1], starts[1:]))
    want = sorted(_canonical(c) for c in measure.find_contours(phi, 0.0))
    assert got == want
    assert list(closed) == [np.allclose(points[a], points[b - 1]) for a, b in zip(starts[:-1], starts[1:])]


def test_zero_contours_of_a_ring_are_two_closed_curves_of_opposite_orientation():
    rr, cc = np.mgrid[:40, :50]
    r2 = (rr - 20) ** 2 + (cc - 22) ** 2
    phi = sdf_from_mask((r2 < 100) & (r2 >= 16))
    points, starts, closed = kernels.zero_contours(phi, 0.0)
    assert closed.all() and len(starts) == 3
    areas = []
    for a, b in zip(starts[:-1], starts[1:]):
        p = points[a:b]
        areas.append(0.5 * np.sum(p[:-1, 0] * p[1:, 1] - p[1:, 0] * p[:-1, 1]))
    assert np.sign(max(areas, key=abs)) != np.sign(min(areas, key=abs))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6), min_area=st.integers(1, 12), smooth=st.booleans())
def test_speck_pixels_match_scipy_labels(seed, min_area, smooth):
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(23, 19)) + rng.normal(0, 0.5)  # white noise: many tiny components
    phi = ndi_smooth(phi) * 10 if smooth else phi
    flip, count = kernels.speck_pixels(np.ascontiguousarray(phi), float(min_area))
    want = ref.speck_pixels(phi, min_area)
    np.testing.assert_array_equal(flip, want)
    assert count == want.sum()


def test_region_moments_and_sign_differences():
    rng = np.random.default_rng(4)
    phi = rng.normal(size=(17, 13))
    n, sr, sc, srr, src, scc = kernels.region_moments(phi)
    r, c = np.nonzero(phi < 0)
    assert (n, sr, sc, srr, src, scc) == (len(r), r.sum(), c.sum(), (r * r).sum(), (r * c).sum(), (c * c).sum())
    other = rng.normal(size=(17, 13))
    assert kernels.sign_differences(phi, other) == np.count_nonzero((phi < 0) != (other < 0))
    hold = (rng.random((17, 13)) < 0.3).astype(np.uint8)
    assert kernels.seen_sign_differences(phi, other, hold) == np.count_nonzero(((phi < 0) != (other < 0)) & (hold == 0))


def test_length_and_edge_match_reference():
    rng = np.random.default_rng(5)
    phi = sdf_from_mask(disk((30, 34), 15, 16, 9)) + rng.normal(0, 0.2, (30, 34))
    g = rng.uniform(0, 1, (30, 34))
    length, edge = kernels.length_and_edge(phi, g, True)
    want_length, want_edge = ref.length_and_edge(phi, g)
    assert length == pytest.approx(want_length, rel=1e-12) and edge == pytest.approx(want_edge, rel=1e-9)
    assert kernels.length_and_edge(phi, np.zeros((1, 1)), False) == (pytest.approx(want_length, rel=1e-12), 0.0)


def test_moved_level_set_is_signed_distance_minus_displacement():
    phi = sdf_from_mask(disk((30, 30), 15, 15, 8))
    segs = contour_segments(phi)
    values = np.full((len(segs), 2), 1.5)
    moved = kernels.moved_level_set(phi, segs, values, 5.0)
    dist, disp = ref.band_distance_values(segs, values, phi.shape, 5.0)
    np.testing.assert_allclose(moved, np.where(phi < 0, -dist, dist) - disp, atol=1e-9)


def test_region_box_and_weighted_mean_probability():
    rng = np.random.default_rng(6)
    stack = rng.normal(size=(5, 12, 9)) + 1.0
    W = rng.dirichlet(np.ones(5))
    mean, prob, areas = kernels.weighted_mean_probability(stack, W)
    np.testing.assert_allclose(mean, np.tensordot(W, stack, axes=1), atol=1e-12)
    np.testing.assert_allclose(prob, np.tensordot(W, (stack < 0).astype(float), axes=1), atol=1e-12)
    np.testing.assert_array_equal(areas, (stack < 0).sum(axis=(1, 2)))
    r, c = np.nonzero(stack[0] < 0)
    assert kernels.region_box(stack[0]) == (r.min(), r.max() + 1, c.min(), c.max() + 1)
    assert kernels.region_box(np.ones((4, 4))) == (0, 0, 0, 0)


def _unsupported_reference(phi, support):
    """scipy.ndimage.label over the inside: components with no more than half their pixels in the support,
    except the one with the most support pixels."""
    from scipy import ndimage

    labels, n = ndimage.label(phi < 0)  # 4-connected by default
    drop = np.zeros(phi.shape, bool)
    ids = np.arange(1, n + 1)
    if n == 0:
        return drop
    sizes = ndimage.sum(np.ones_like(phi), labels, ids)
    inside = ndimage.sum(support < 0, labels, ids)
    best = ids[np.argmax(inside)]  # ties: the first label in scan order, as the kernel's first root
    for i, s, k in zip(ids, sizes, inside):
        if i != best and 2 * k < s:
            drop |= labels == i
    return drop


def ndimage_smooth_noise(rng, shape):
    """A smooth random field: its negative part has several components of various sizes."""
    from scipy import ndimage

    return ndimage.gaussian_filter(rng.normal(size=shape), 2.0) + rng.uniform(-0.05, 0.15)


def test_unsupported_components_matches_a_scipy_reference():
    rng = np.random.default_rng(5)
    for _ in range(30):
        phi = ndimage_smooth_noise(rng, (40, 50))
        support = ndimage_smooth_noise(rng, (40, 50))
        drop, count = kernels.unsupported_components(phi, support)
        ref = _unsupported_reference(phi, support)
        assert np.array_equal(drop, ref) and count == ref.sum()


def test_unsupported_components_keeps_split_halves_and_drops_an_island():
    rr, cc = np.mgrid[:40, :60]
    sampled = np.where(((rr - 20) / 8.0) ** 2 + ((cc - 25) / 18.0) ** 2 <= 1, -1.0, 1.0)
    halves = ((rr - 20) ** 2 + (cc - 15) ** 2 <= 36) | ((rr - 20) ** 2 + (cc - 35) ** 2 <= 36)
    island = (rr - 20) ** 2 + (cc - 54) ** 2 <= 9
    phi = np.where(halves | island, -1.0, 1.0)
    drop, count = kernels.unsupported_components(phi, sampled)
    assert np.array_equal(drop, island) and count == island.sum()
    # a contour that moved off its sampled region entirely is kept (the best-supported component)
    far = np.where((rr - 20) ** 2 + (cc - 54) ** 2 <= 16, -1.0, 1.0)
    assert kernels.unsupported_components(far, sampled)[1] == 0
