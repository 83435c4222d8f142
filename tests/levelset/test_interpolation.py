"""The shape key outlines imply between them: centroid path and blended signed distances."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pfseg.levelset.interpolation import (
    AREA_BOUNDS,
    bracket,
    centroid_path,
    implied_area,
    interpolated_sdfs,
    with_area,
)
from tests.helpers import dice, disk


def test_bracket_names_the_two_keys_and_the_weight():
    assert bracket(7, [0, 5, 10]) == (5, 10, 0.4)
    assert bracket(1, [0, 5, 10]) == (0, 5, 0.2)


@given(
    st.lists(st.integers(1, 6), min_size=1, max_size=5),
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(0.0, 1.0),
)
def test_the_centroid_path_follows_a_straight_motion_exactly(gaps, vr, vc, where):
    times = np.concatenate([[0], np.cumsum(gaps)]).astype(float)
    points = np.stack([10 + vr * times, 20 + vc * times], axis=1)
    t = where * times[-1]
    assert np.allclose(centroid_path(times, points, t), [10 + vr * t, 20 + vc * t])


def test_the_centroid_path_passes_through_every_key_and_curves_between():
    times = np.array([0.0, 5.0, 10.0, 15.0])
    points = np.stack([times, (times - 7.5) ** 2 / 5], axis=1)  # a parabola
    for t, p in zip(times, points):
        assert np.allclose(centroid_path(times, points, t), p)
    mid = centroid_path(times, points, 7.5)
    assert mid[1] < (points[1, 1] + points[2, 1]) / 2  # below the chord, as the parabola is
    with pytest.raises(ValueError, match="two points"):
        centroid_path(times[:1], points[:1], 0.0)


def test_a_disk_that_moves_keeps_its_size_between_two_keys():
    shape = (40, 60)
    keys = {0: disk(shape, 20, 12, 6), 10: disk(shape, 20, 48, 6)}  # the two outlines do not even overlap
    sdfs = interpolated_sdfs(keys, [5])
    assert dice(sdfs[5] < 0, disk(shape, 20, 30, 6)) > 0.95


def test_between_a_small_and_a_large_key_the_size_is_between():
    shape = (50, 50)
    keys = {0: disk(shape, 25, 25, 5), 4: disk(shape, 25, 25, 15)}
    areas = [int((s < 0).sum()) for s in interpolated_sdfs(keys, [1, 2, 3]).values()]
    assert keys[0].sum() < areas[0] < areas[1] < areas[2] < keys[4].sum()
    # two keys imply the area halfway between theirs (a straight line through two areas), the same centre
    assert dice(interpolated_sdfs(keys, [2])[2] < 0, disk(shape, 25, 25, np.sqrt((5**2 + 15**2) / 2))) > 0.95


def test_the_implied_area_follows_a_cone_through_several_keys():
    """A cone's slices (radius linear in the slice) have areas on a parabola, which the cubic through four
    keys follows where the straight line between two of them would not."""
    radius = {t: 4 + 2 * t for t in (0, 3, 6, 9)}
    order, areas = sorted(radius), [np.pi * radius[t] ** 2 for t in sorted(radius)]
    for t in (4, 5):
        assert abs(implied_area(order, areas, t) - np.pi * (4 + 2 * t) ** 2) < 0.03 * np.pi * (4 + 2 * t) ** 2
    straight = (areas[1] + areas[2]) / 2
    assert abs(implied_area(order, areas, 4.5) - np.pi * 13**2) < abs(straight - np.pi * 13**2)


def test_an_implied_area_is_kept_near_the_two_keys():
    order, areas = [0, 1, 2, 3], [1000.0, 10.0, 10.0, 1000.0]  # the cubic dips below zero between 1 and 2
    assert AREA_BOUNDS[0] * 10 <= implied_area(order, areas, 1.5) <= AREA_BOUNDS[1] * 10


def test_with_area_shifts_the_level_to_the_asked_area():
    rng = np.random.default_rng(0)
    sdf = rng.normal(size=(30, 40))
    for area in (1, 57, 600):
        assert int((with_area(sdf, area) < 0).sum()) == area


def test_interpolation_refuses_what_it_cannot_do():
    shape = (20, 20)
    with pytest.raises(ValueError, match="two key outlines"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4)}, [1])
    with pytest.raises(ValueError, match="empty"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4), 4: np.zeros(shape, bool)}, [1])
    with pytest.raises(ValueError, match="strictly between"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4), 4: disk(shape, 10, 10, 4)}, [4])


def test_keys_in_two_pieces_are_blended_where_they_are():
    """A part that ends between two keys: its centroid says where neither part is, so nothing is moved."""
    from pfseg.levelset import sdf_from_mask

    shape = (40, 60)
    both = disk(shape, 20, 12, 6) | disk(shape, 20, 48, 6)
    keys = {0: both, 4: disk(shape, 20, 12, 6)}
    out = interpolated_sdfs(keys, [2])[2]
    plain = with_area(
        0.5 * sdf_from_mask(keys[0]) + 0.5 * sdf_from_mask(keys[4]),
        implied_area([0, 4], [both.sum(), keys[4].sum()], 2),
    )
    assert np.array_equal(out < 0, plain < 0)
    assert (out[:, :30] < 0).sum() > 0.8 * keys[4].sum()  # the part that goes on stays where it is
