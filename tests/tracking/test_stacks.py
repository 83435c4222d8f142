import numpy as np

import pfseg.tracking.particle as particle
from pfseg.config import load_config
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.stacks import HEADROOM, StackPool
from tests.helpers import moving_disk_sequence


def test_a_buffer_is_reused_only_once_no_array_uses_it():
    pool = StackPool()
    first = pool.take((3, 4, 5))
    assert first.shape == (3, 4, 5) and first.flags.c_contiguous and first.dtype == np.float64
    views = [first[i] for i in range(3)]  # what a cloud keeps of a step's stack
    del first
    second = pool.take((3, 4, 5))
    assert len(pool) == 2 and not any(np.shares_memory(v, second) for v in views)
    del views
    third = pool.take((3, 4, 5))  # the first buffer is free again
    assert len(pool) == 2 and not np.shares_memory(third, second)


def test_a_free_buffer_too_small_is_let_go_for_a_larger_one():
    pool = StackPool()
    small = pool.take((2, 10, 10))
    del small
    fits = pool.take((2, 10, 10 + 1))  # within the headroom: the same buffer
    assert len(pool) == 1
    del fits
    grown = pool.take((2, 10, int(10 * HEADROOM) + 2))
    assert len(pool) == 1 and grown.shape == (2, 10, int(10 * HEADROOM) + 2)
    pool.clear()
    assert len(pool) == 0


def test_reused_stacks_leave_every_result_as_new_ones_do(monkeypatch):
    # a key frame in the middle: both directions tracked, each step's stack taken while the last one's cloud lives
    frames, truth = moving_disk_sequence(n_frames=6)
    config = load_config(overrides=["tracker.n_particles=6", "tracker.workers=1", "tracker.mt_iterations=4"])

    def masks():
        tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(3))
        try:
            result = run_schedule(tracker, frames, {3: truth[3]})
        finally:
            tracker.close()
        frames_kept = tracker.history.frames.values()
        return np.stack(result.masks), [np.concatenate([f.log_weights, f.points.ravel()]) for f in frames_kept]

    reused, reused_w = masks()

    class Fresh(StackPool):
        def take(self, shape):
            return np.empty(shape)

    monkeypatch.setattr(particle, "StackPool", Fresh)
    fresh, fresh_w = masks()
    assert np.array_equal(reused, fresh)
    assert all(np.array_equal(a, b) for a, b in zip(reused_w, fresh_w))
