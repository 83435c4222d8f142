import numpy as np
import pytest

from pfseg.levelset import sdf_from_mask
from pfseg.levelset.energy import Flow, energy, region_gain
from pfseg.tracking.redetect import MIN_GAIN_SHARE, detect, valid_correlation


def disk(shape, centre, radius):
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    return (rr - centre[0]) ** 2 + (cc - centre[1]) ** 2 <= radius**2


def flow(potential="truncated"):
    return Flow(stats="fixed", fixed_means=(1.0, 0.0), potential=potential, mu=0.0)


@pytest.mark.parametrize("potential", ["squared", "lorentzian", "leclerc", "truncated"])
def test_region_gain_sums_to_the_region_energy_difference(potential):
    rng = np.random.default_rng(0)
    image = disk((40, 50), (20, 22), 8) + rng.normal(0, 0.3, (40, 50))
    f = flow(potential)
    inside = disk((40, 50), (18, 25), 7)
    empty = np.ones((40, 50))  # no region: every pixel outside
    window = (0, 40, 0, 50)
    e_region = energy(image, sdf_from_mask(inside), f, window=window)["region"]
    e_empty = energy(image, empty, f, window=window)["region"]
    gain = region_gain(image, 1.0, 0.0, f)
    assert gain[inside].sum() == pytest.approx(e_empty - e_region, rel=1e-9, abs=1e-9)
    # a pixel at the inside mean gains 1, at the outside mean loses 1, at the midpoint nothing
    g = region_gain(np.array([[1.0, 0.0, 0.5]]), 1.0, 0.0, f)[0]
    assert g == pytest.approx([1.0, -1.0, 0.0])


def test_detect_finds_the_seen_part_of_a_shifted_object():
    shape = (90, 120)
    rng = np.random.default_rng(1)
    truth = disk(shape, (45, 80), 12)
    image = truth + rng.normal(0, 0.4, shape)
    held = np.zeros(shape, bool)
    held[:, 30:75] = True  # an occluder over the last estimate and the object's left part
    image[held] = 0.5
    last = disk(shape, (40, 50), 12)  # where the cloud believes it is, behind the occluder
    found = detect(region_gain(image, 1.0, 0.0, flow()), last, margin=5)
    assert found is not None
    assert np.hypot(*(found.centre - [45, 80])) < 3.0
    assert found.gain > MIN_GAIN_SHARE * last.sum()


def test_detect_finds_nothing_where_everything_is_hidden_or_background():
    shape = (60, 80)
    rng = np.random.default_rng(2)
    image = rng.normal(0, 0.4, shape)  # background only
    image[:, 20:60] = 0.5  # and an occluder
    last = disk(shape, (30, 40), 10)
    assert detect(region_gain(image, 1.0, 0.0, flow()), last, margin=5) is None
    assert detect(np.zeros(shape), last, margin=5) is None
    assert detect(np.ones(shape), np.zeros(shape, bool), margin=5) is None  # nothing to look for
    with pytest.raises(ValueError, match="same shape"):
        detect(np.zeros((10, 10)), np.zeros((10, 11), bool), margin=1)


def test_valid_correlation_matches_the_direct_sum():
    rng = np.random.default_rng(3)
    image, kernel = rng.normal(size=(13, 17)), rng.normal(size=(4, 6))
    direct = np.array([[np.sum(image[i : i + 4, j : j + 6] * kernel) for j in range(12)] for i in range(10)])
    assert np.allclose(valid_correlation(image, kernel), direct)
