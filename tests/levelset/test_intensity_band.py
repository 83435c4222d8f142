"""An implied outline's boundary moved by the intensities the key outlines show."""

import numpy as np

from pfseg.levelset import sdf_from_mask
from pfseg.levelset.intensity_band import (
    BAND,
    GAIN_GRID,
    GainTrial,
    best_gain,
    intensity_ratio,
    refined,
)

from ..helpers import dice, disk

SHAPE = (40, 40)


def bright_disk(radius, noise, seed=0):
    rng = np.random.default_rng(seed)
    truth = disk(SHAPE, 20, 20, radius)
    return np.clip(0.3 + 0.4 * truth + rng.normal(0, noise, SHAPE), 0, 1), truth


def test_the_ratio_says_bright_is_inside_when_the_keys_are_bright_inside():
    frames, keys = zip(*(bright_disk(r, 0.05, seed) for seed, r in enumerate((8, 9))))
    ratio = intensity_ratio(frames, {0: keys[0], 1: keys[1]})
    assert ratio(np.array([[0.7]]))[0, 0] > 2 and ratio(np.array([[0.3]]))[0, 0] < -2
    assert len(ratio.edges) == len(ratio.log_ratio) + 1


def test_no_gain_leaves_the_outline_and_a_gain_moves_it_onto_the_edge():
    frame, truth = bright_disk(10, 0.05)
    ratio = intensity_ratio([frame], {0: truth})(frame)
    guess = sdf_from_mask(disk(SHAPE, 21, 19, 8))  # 2 px too small and 1 px off
    assert np.array_equal(refined(guess, ratio, 0.0), guess < 0)
    moved = refined(guess, ratio, 1.0)
    assert dice(moved, truth) > 0.97 > dice(guess < 0, truth)
    far = np.abs(sdf_from_mask(guess < 0)) > BAND
    assert np.array_equal(moved[far], (guess < 0)[far])  # beyond the band nothing moves


def test_the_gain_is_zero_where_the_image_shows_nothing_and_above_where_it_shows_the_edge():
    rng = np.random.default_rng(3)
    truth, guess = disk(SHAPE, 20, 20, 10), sdf_from_mask(disk(SHAPE, 20, 21, 9))
    seen_key, other = rng.uniform(0, 1, (2, *SHAPE))  # the ratio from one frame, the trial on another: as in use
    blind = intensity_ratio([seen_key], {0: truth})(other)
    gain, scores = best_gain([GainTrial(guess, blind, truth)])
    assert gain == 0.0 and set(scores) == set(GAIN_GRID)
    frame, _ = bright_disk(10, 0.05)
    seen = intensity_ratio([frame], {0: truth})(frame)
    gain, scores = best_gain([GainTrial(guess, seen, truth)])
    assert gain > 0 and scores[gain] > scores[0.0]
    assert best_gain([]) == (0.0, {})


def test_a_trial_scale_multiplies_the_gain():
    frame, truth = bright_disk(10, 0.05)
    ratio = intensity_ratio([frame], {0: truth})(frame)
    guess = sdf_from_mask(disk(SHAPE, 20, 20, 8))
    trial = GainTrial(guess, ratio, truth, scale=0.5)
    _, scores = best_gain([trial])
    assert scores[2.0] == dice(refined(guess, ratio, 1.0), truth)
