import numpy as np
import pytest

from pfseg.levelset import (
    closed_length,
    mask_polygons,
    polygon_area,
    reinitialise,
    resample_closed,
    sdf_from_mask,
    sdf_from_polygons,
)

from ..helpers import disk


def test_sdf_from_mask_sign_and_distance():
    m = disk((41, 41), 20, 20, 10)
    phi = sdf_from_mask(m)
    assert (phi[m] < 0).all() and (phi[~m] > 0).all()
    assert phi[20, 20] == pytest.approx(-10.5, abs=1.0)
    assert phi[20, 40] == pytest.approx(9.5, abs=1.0)


def test_sdf_from_mask_empty_and_full():
    assert (sdf_from_mask(np.zeros((5, 5), bool)) > 0).all()
    assert (sdf_from_mask(np.ones((5, 5), bool)) < 0).all()


def test_reinitialise_gives_distance_to_circle():
    rr, cc = np.mgrid[:60, :60]
    true_sdf = np.hypot(rr - 30.2, cc - 29.7) - 15.0
    # a badly scaled but smooth function with the same zero level
    phi = reinitialise(2.5 * true_sdf + 0.05 * true_sdf**3, 5.0)
    band = np.abs(true_sdf) < 4
    assert np.abs(phi[band] - true_sdf[band]).max() < 0.15
    assert (np.abs(phi) <= 5.0).all()
    assert np.array_equal(phi < 0, true_sdf < 0)


def test_polygon_and_mask_sdf_agree():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    poly = np.column_stack([25 + 12 * np.sin(t), 24 + 12 * np.cos(t)])
    phi_poly = sdf_from_polygons([poly], (50, 50))
    rr, cc = np.mgrid[:50, :50]
    exact = np.hypot(rr - 25, cc - 24) - 12
    assert np.abs(phi_poly - exact).max() < 0.05


def test_mask_polygons_outline_and_hole():
    m = disk((40, 40), 20, 20, 12) & ~disk((40, 40), 20, 20, 4)
    polys = mask_polygons(m)
    assert len(polys) == 2
    lengths = sorted(closed_length(p) for p in polys)
    assert lengths[0] == pytest.approx(2 * np.pi * 4.5, rel=0.15)
    assert lengths[1] == pytest.approx(2 * np.pi * 12.5, rel=0.1)


def test_mask_polygons_closed_at_image_border():
    m = np.zeros((10, 10), bool)
    m[:4, :4] = True
    (poly,) = mask_polygons(m)
    assert poly.min() >= -0.5 and abs(polygon_area(poly)) == pytest.approx(16, abs=2.5)


def test_resample_closed_equal_arclength():
    square = np.array([[0, 0], [0, 10], [10, 10], [10, 0]], float)
    pts = resample_closed(square, 40)
    steps = np.hypot(*(np.roll(pts, -1, 0) - pts).T)
    np.testing.assert_allclose(steps, 1.0, atol=1e-9)
    np.testing.assert_allclose(pts[0], [0, 0])


@pytest.mark.parametrize("bad", [np.zeros((1, 2)), np.zeros((5, 3))])
def test_resample_closed_validates(bad):
    with pytest.raises(ValueError, match="points must be"):
        resample_closed(bad, 10)


def test_drop_specks_removes_islands_and_pinholes_only():
    from pfseg.levelset import drop_specks

    m = disk((40, 40), 20, 20, 10)
    m[20, 20] = False  # a pinhole
    m[3, 3] = True  # an island
    phi = drop_specks(sdf_from_mask(m), 4, 5.0)
    assert np.array_equal(phi < 0, disk((40, 40), 20, 20, 10))
    clean = sdf_from_mask(disk((40, 40), 20, 20, 10))
    assert drop_specks(clean, 4, 5.0) is clean
