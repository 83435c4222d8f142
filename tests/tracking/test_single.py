import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.tracking import TRACKERS, run_schedule, schedule

from ..helpers import dice, moving_disk_sequence


def test_schedule_single_key_at_start():
    assert schedule(4, [0]) == [(0, None), (1, 0), (2, 1), (3, 2)]


def test_schedule_key_in_the_middle_runs_both_ways():
    order = schedule(5, [2])
    assert order == [(2, None), (3, 2), (4, 3), (1, 2), (0, 1)]


def test_schedule_several_keys_each_frame_once():
    order = schedule(10, [3, 7])
    targets = [t for t, _ in order]
    assert sorted(targets) == list(range(10))
    assert dict(order)[6] == 5 and dict(order)[8] == 7 and dict(order)[0] == 1
    for t, s in order:
        assert s is None or targets.index(s) < targets.index(t)


def test_schedule_validates():
    with pytest.raises(ValueError):
        schedule(3, [5])


@pytest.mark.parametrize("stats", ["band", "fixed", "window"])
def test_single_tracker_follows_moving_disk(stats):
    frames, truth = moving_disk_sequence(n_frames=8, shape=(48, 56), noise=0.08)
    config = load_config(overrides=[f"energy.region_stats={stats}"])
    tracker = TRACKERS["single"](config, np.random.default_rng(0))
    result = run_schedule(tracker, frames, {0: truth[0]})
    scores = [dice(m, t) for m, t in zip(result.masks, truth)]
    assert min(scores) > 0.93
    assert result.frames[0].is_key and result.frames[3].source == 2


def test_single_tracker_from_middle_key_frame():
    frames, truth = moving_disk_sequence(n_frames=9, shape=(48, 56), noise=0.05)
    tracker = TRACKERS["single"](load_config(), np.random.default_rng(0))
    result = run_schedule(tracker, frames, {4: truth[4]})
    assert [f.source for f in result.frames] == [1, 2, 3, 4, None, 4, 5, 6, 7]
    assert min(dice(m, t) for m, t in zip(result.masks, truth)) > 0.93
