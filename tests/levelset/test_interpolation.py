"""The shape key outlines imply between them: centroid path and blended signed distances."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pfseg.levelset.interpolation import bracket, centroid_path, interpolated_sdfs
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
    assert dice(interpolated_sdfs(keys, [2])[2] < 0, disk(shape, 25, 25, 10)) > 0.95


def test_interpolation_refuses_what_it_cannot_do():
    shape = (20, 20)
    with pytest.raises(ValueError, match="two key outlines"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4)}, [1])
    with pytest.raises(ValueError, match="empty"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4), 4: np.zeros(shape, bool)}, [1])
    with pytest.raises(ValueError, match="strictly between"):
        interpolated_sdfs({0: disk(shape, 10, 10, 4), 4: disk(shape, 10, 10, 4)}, [4])
