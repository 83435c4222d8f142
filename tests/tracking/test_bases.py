import numpy as np
import pytest

from pfseg.levelset import sdf_from_mask
from pfseg.tracking.bases import AffineBasis, DeformBasis, contour_parametrisation, periodic_basis_matrix
from pfseg.tracking.shape import ShapeMemory

from ..helpers import dice, disk


@pytest.mark.parametrize("kind", ["spline", "fourier"])
@pytest.mark.parametrize("K", [3, 8, 9])
def test_interpolation_is_periodic_and_interpolates_knots(kind, K):
    knots = np.arange(K) / K
    np.testing.assert_allclose(periodic_basis_matrix(knots, K, kind), np.eye(K), atol=1e-12)
    s = np.linspace(0, 1, 37)
    np.testing.assert_allclose(periodic_basis_matrix(s, K, kind), periodic_basis_matrix(s + 1.0, K, kind), atol=1e-12)
    np.testing.assert_allclose(periodic_basis_matrix(s, K, kind).sum(axis=1), 1.0, atol=1e-12)  # constants reproduced
    # continuity across the wrap-around point
    eps = 1e-6
    B = periodic_basis_matrix(np.array([1 - eps, 0.0]), K, kind)
    np.testing.assert_allclose(B[0], B[1], atol=1e-4)


def test_fourier_reproduces_band_limited_signal():
    K = 9

    def f(s):
        return 1 + 0.5 * np.cos(2 * np.pi * s) - 0.3 * np.sin(4 * np.pi * s)

    s = np.linspace(0, 1, 50, endpoint=False)
    got = periodic_basis_matrix(s, K, "fourier") @ f(np.arange(K) / K)
    np.testing.assert_allclose(got, f(s), atol=1e-12)


def test_basis_validates():
    with pytest.raises(ValueError, match="K must be >= 3"):
        periodic_basis_matrix(np.zeros(3), 2)
    with pytest.raises(ValueError, match="kind"):
        periodic_basis_matrix(np.zeros(3), 5, "wavelet")


@pytest.fixture
def blob():
    mask = disk((64, 70), 32, 34, 15) | disk((64, 70), 26, 44, 8)
    return mask, sdf_from_mask(mask)


@pytest.mark.parametrize("basis", [DeformBasis(8), DeformBasis(6, "fourier"), AffineBasis()])
def test_identity_state_leaves_contour_unchanged(basis, blob):
    mask, phi = blob
    out = basis.apply(phi, np.zeros(basis.dim), 7.0)
    assert np.array_equal(out < 0, mask)


def test_deform_translation_moves_the_region(blob):
    mask, phi = blob
    out = DeformBasis(8).apply(phi, np.r_[3.0, -2.0, np.zeros(8)], 7.0)
    assert dice(out < 0, np.roll(np.roll(mask, 3, axis=0), -2, axis=1)) > 0.98


def test_deform_uniform_normal_displacement_grows_disk():
    mask = disk((60, 60), 30, 30, 12)
    out = DeformBasis(8).apply(sdf_from_mask(mask), np.r_[0.0, 0.0, np.full(8, 3.0)], 7.0)
    assert dice(out < 0, disk((60, 60), 30, 30, 15)) > 0.97


def test_deform_local_bump_only_moves_near_its_basis_point():
    mask = disk((60, 60), 30, 30, 12)
    v = np.zeros(10)
    v[2] = 4.0  # the first basis point: the top-most contour point
    out = DeformBasis(8).apply(sdf_from_mask(mask), v, 7.0) < 0
    grown = out & ~mask
    rows, cols = np.nonzero(grown)
    assert grown.sum() > 10 and rows.mean() < 24  # the bump is at the top of the disk
    assert (mask & ~out).sum() <= 0.2 * grown.sum()  # a cubic spline rings a little below zero elsewhere


def test_affine_scaling_about_centroid():
    mask = disk((80, 80), 40, 40, 10)
    out = AffineBasis().apply(sdf_from_mask(mask), np.r_[0.2, 0, 0, 0.2, 0, 0], 7.0) < 0
    assert dice(out, disk((80, 80), 40, 40, 12)) > 0.97


def test_contour_parametrisation_covers_unit_interval(blob):
    _, phi = blob
    segments, s = contour_parametrisation(phi, 7.0)
    assert s.min() == pytest.approx(0.0) and s.max() == pytest.approx(1.0)
    lengths = np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
    np.testing.assert_allclose(np.diff(s, axis=1).ravel() * lengths.sum(), lengths, rtol=1e-9)


def test_shape_memory_follows_affine_pose():
    key = np.zeros((90, 90), bool)
    key[35:55, 25:65] = True  # a 20 x 40 bar
    memory = ShapeMemory(sdf_from_mask(key), key, 7.0)
    moved = np.zeros_like(key)
    moved[25:65, 35:55] = True  # the same bar turned a quarter turn
    carried, rotation = memory.carried(moved, previous_rotation=1.4)
    assert abs(abs(rotation) - np.pi / 2) < 0.05
    assert dice(carried < 0, moved) > 0.95
    shifted = np.roll(key, 7, axis=1)
    carried, rotation = memory.carried(shifted)
    assert abs(rotation) < 0.05 and dice(carried < 0, shifted) > 0.97


def test_shape_memory_keeps_the_believed_size_for_the_hidden_share():
    key = np.zeros((90, 90), bool)
    key[35:55, 25:65] = True  # 800 px, oriented
    memory = ShapeMemory(sdf_from_mask(key), key, 7.0)
    seen = np.zeros_like(key)
    seen[35:55, 25:45] = True  # the left half is all that is still seen

    def area(phi):
        return int((phi < 0).sum())

    assert abs(area(memory.carried(seen)[0]) - 400) < 40  # alone, it carries the key shape at the seen size
    # half the outline hidden: the geometric mean of the seen size and the believed one
    assert abs(area(memory.carried(seen, prior_area=800, prior_share=0.5)[0]) - np.sqrt(400 * 800)) < 40
    assert abs(area(memory.carried(seen, prior_area=800, prior_share=1.0)[0]) - 800) < 60
    disk_key = disk((90, 90), 45, 45, 12)  # not oriented: the scale alone
    round_memory = ShapeMemory(sdf_from_mask(disk_key), disk_key, 7.0)
    small = disk((90, 90), 45, 45, 6)
    assert abs(area(round_memory.carried(small, prior_area=disk_key.sum(), prior_share=1.0)[0]) - disk_key.sum()) < 20


def test_remembered_size_follows_what_is_seen_and_keeps_what_is_hidden():
    from pfseg.tracking.occlusion import remembered_size

    assert remembered_size(800.0, 400.0, 0.0) == pytest.approx(400.0)
    assert remembered_size(800.0, 400.0, 1.0) == pytest.approx(800.0)
    assert remembered_size(800.0, 200.0, 0.5) == pytest.approx(400.0)
    assert remembered_size(800.0, 0.0, 0.2) == 800.0 and remembered_size(0.0, 300.0, 0.9) == 300.0


@pytest.mark.parametrize("kind", ["spline", "fourier"])
@pytest.mark.parametrize("K", [3, 8, 9])
def test_periodic_values_equal_the_basis_matrix(kind, K):
    from pfseg.tracking.bases import periodic_values

    rng = np.random.default_rng(K)
    knots = rng.normal(size=K)
    s = rng.uniform(0, 1, 200)
    np.testing.assert_allclose(periodic_values(s, knots, kind), periodic_basis_matrix(s, K, kind) @ knots, atol=1e-12)


def test_contour_parametrisation_matches_reference_with_several_components():
    from ..levelset import reference as ref

    mask = disk((60, 70), 25, 25, 12) | disk((60, 70), 30, 55, 7) | disk((60, 70), 2, 40, 5)  # one on the border
    mask[25, 25] = False  # a pinhole: a tiny component
    phi = sdf_from_mask(mask)
    segments, s = contour_parametrisation(phi, 7.0)
    want_segments, want_s = ref.contour_parametrisation(phi, 7.0)
    np.testing.assert_allclose(segments, want_segments, atol=1e-12)
    np.testing.assert_allclose(s, want_s, atol=1e-12)
    empty_segments, empty_s = contour_parametrisation(np.ones((5, 5)), 7.0)
    assert empty_segments.shape == (0, 4) and empty_s.shape == (0, 2)


def test_deform_move_equals_its_steps(blob):
    """DeformBasis.apply is one compiled call; it must do what its steps do one by one."""
    from pfseg.levelset import kernels, reinitialise
    from pfseg.tracking.bases import periodic_values

    _, phi = blob
    v = np.r_[0.7, -1.2, np.linspace(-1.5, 1.0, 8)]
    got = DeformBasis(8).apply(phi, v, 7.0)
    segments, s = contour_parametrisation(phi, 7.0)
    ends = periodic_values(s.ravel(), v[2:], "spline").reshape(-1, 2)
    moved = kernels.moved_level_set(phi, segments, ends, 7.0)
    moved = kernels.warp_affine(moved, 1.0, 0.0, 0.0, 1.0, -v[0], -v[1], 7.0, *phi.shape)
    np.testing.assert_array_equal(got, reinitialise(moved, 7.0))


def test_affine_move_matches_warp_about_the_centroid(blob):
    from pfseg.levelset import kernels, reinitialise

    _, phi = blob
    v = np.r_[0.1, -0.05, 0.08, -0.1, 1.5, -2.0]
    got = AffineBasis().apply(phi, v, 7.0)
    centre = np.argwhere(phi < 0).mean(axis=0)
    Minv = np.linalg.inv(np.eye(2) + v[:4].reshape(2, 2))
    offset = centre - Minv @ (centre + v[4:])
    want = kernels.warp_affine(phi, *Minv.ravel(), *offset, 7.0, *phi.shape)
    np.testing.assert_allclose(got, reinitialise(want, 7.0), atol=1e-9)
