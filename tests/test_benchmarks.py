"""The robust benchmark's generators: each seed a different, reproducible sequence within the stated ranges."""

import numpy as np
import pytest

from benchmarks.generators import COMMON, KINDS
from benchmarks.kinds import GENERATORS, make_sequence
from benchmarks.robust import case_row, parse_seeds, suspect_quality


@pytest.mark.parametrize("kind", list(GENERATORS))
def test_each_kind_is_reproducible_and_within_its_ranges(kind):
    a, b, other = make_sequence(kind, 3), make_sequence(kind, 3), make_sequence(kind, 4)
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.truth, b.truth)
    assert a.frames.shape != other.frames.shape or not np.array_equal(a.frames, other.frames)
    T, h, w = a.frames.shape
    lo, hi = KINDS[kind].get("n_frames", COMMON["n_frames"])
    assert lo <= T <= hi and COMMON["height"][0] <= h <= COMMON["height"][1]
    assert COMMON["width"][0] <= w <= COMMON["width"][1]
    assert np.isfinite(a.frames).all() and a.truth.shape == a.frames.shape
    r_lo, r_hi = KINDS[kind].get("radius", COMMON["radius"])
    radius = np.sqrt(a.truth[0].sum() / np.pi)
    # the sliver of kind h starts thin; every other kind starts at its drawn size (the shape's ripple aside)
    assert radius > 0 and (kind == "h" or 0.75 * r_lo <= radius <= 1.25 * r_hi)


def test_scores_and_suspect_quality():
    truth = np.zeros((4, 10, 10), bool)
    truth[:, 2:8, 2:8] = True
    d = np.array([1.0, 0.9, 0.4, 0.7])
    row = case_row("x", "a", "m", d, truth, {0: truth[0]}, 0.1, suspect=[False, False, True, False])
    assert row["frames"] == 3 and row["counted"] == 0 and abs(row["mean"] - 2.0 / 3) < 1e-9
    q = suspect_quality([row])
    assert q["poor_frames"] == 2 and q["flagged"] == 1 and q["recall"] == 0.5 and q["precision"] == 1.0
    assert parse_seeds("0-2,7") == [0, 1, 2, 7]
