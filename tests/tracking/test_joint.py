"""Several objects stepped side by side: coupling, disjoint masks, and the one-object schedule unchanged."""

import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.metrics import dice
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.frame_result import Patch
from pfseg.tracking.joint import PAINT_TENURE, _others, _ring, outside_painted, run_joint
from pfseg.tracking.schedule import ScheduledRun

from ..helpers import disk


def two_touching_disks(n_frames=5, shape=(48, 64), seed=0):
    """Two disks of the same intensity that touch: alone, each tracker leaks into the other."""
    rng = np.random.default_rng(seed)
    left = np.stack([disk(shape, 24, 20 + 0.5 * t, 10) for t in range(n_frames)])
    right = np.stack([disk(shape, 24, 41 - 0.5 * t, 10) & ~left[t] for t in range(n_frames)])
    frames = np.clip(0.2 + 0.6 * (left | right) + rng.normal(0, 0.04, left.shape), 0, 1)
    return frames, left, right


def trackers(n, method="deform_pfmt"):
    config = load_config(overrides=[f"tracker.method={method}", "tracker.n_particles=8", "tracker.workers=1"])
    return [TRACKERS[method](config, np.random.default_rng(0)) for _ in range(n)]


def test_outside_painted_fills_the_others_with_the_ring_mean():
    image = np.zeros((20, 20))
    own = disk((20, 20), 10, 6, 3)
    others = disk((20, 20), 10, 15, 3)
    image[:, :] = 0.3
    image[own] = 0.9
    image[others] = 0.9
    painted = outside_painted(image, others, own, band=2.0)
    assert np.allclose(painted[others], 0.3) and np.array_equal(painted[~others], image[~others])
    ring = _ring(own, 2)
    assert not (ring & own).any() and ring.sum() > 0
    # the ring of the NumPy definition: within 2 steps (4-connected dilation) of the region
    from scipy import ndimage

    assert np.array_equal(ring, ndimage.binary_dilation(own, iterations=2) & ~own)


def test_others_use_this_frame_or_a_neighbour_only_and_what_they_held():
    frames, left, right = two_touching_disks()
    a, b = trackers(2)
    ra, rb = ScheduledRun(a, 5, {0: left[0]}), ScheduledRun(b, 5, {3: right[3]})
    runs, tenures = [ra, rb], [{}, {}]
    assert np.array_equal(_others(runs, tenures, 0, 3), right[3])  # b's outline on its key frame
    assert _others(runs, tenures, 0, 0) is None  # b is nowhere near frame 0 yet
    rb.advance(frames[3])
    mask = rb.results[3].mask
    held = np.where(mask, PAINT_TENURE, 0)
    held[: mask.shape[0] // 2] = np.where(mask[: mask.shape[0] // 2], PAINT_TENURE - 1, 0)  # the top half is new
    tenures[1][3] = Patch.of(held.astype(np.uint16))
    expected = mask.copy()
    expected[: mask.shape[0] // 2] = False
    assert np.array_equal(_others(runs, tenures, 0, 4), expected)  # a neighbouring frame, what it held long
    for tr in (a, b):
        tr.close()


def test_the_longer_holder_keeps_a_shared_pixel():
    """A second object that goes over to the first (its own object gone) does not take the first's pixels."""
    frames, left, right = two_touching_disks()
    frames = frames.copy()
    frames[2:] = np.clip(0.2 + 0.6 * left[2:] + 0.04 * np.random.default_rng(1).normal(size=left[2:].shape), 0, 1)
    for coupling in ("settle", "outside"):
        results = run_joint(trackers(2), frames, [{0: left[0]}, {0: right[0]}], coupling=coupling)
        assert min(dice(m, t) for m, t in zip(results[0].masks, left)) > 0.9


@pytest.mark.parametrize("coupling", ["settle", "outside"])
def test_joint_masks_are_disjoint(coupling):
    frames, left, right = two_touching_disks()
    results = run_joint(trackers(2), frames, [{0: left[0]}, {0: right[0]}], coupling=coupling)
    assert not (results[0].masks & results[1].masks).any()


def test_outside_coupling_keeps_touching_look_alikes_apart():
    """Alone (or coupled only by giving shared pixels to the more probable) one disk swallows the other."""
    frames, left, right = two_touching_disks()
    coupled = run_joint(trackers(2), frames, [{0: left[0]}, {0: right[0]}], coupling="outside")
    apart = run_joint(trackers(2), frames, [{0: left[0]}, {0: right[0]}], coupling="settle")
    worst = [min(min(dice(m, t) for m, t in zip(r.masks, truth)) for r, truth in zip(rs, (left, right)))
             for rs in (coupled, apart)]  # fmt: skip
    assert worst[0] > 0.85
    assert worst[1] < worst[0]


def test_each_object_keeps_its_own_key_frames():
    frames, left, right = two_touching_disks()
    results = run_joint(trackers(2), frames, [{0: left[0]}, {4: right[4]}])
    assert [f.source for f in results[0].frames] == [None, 0, 1, 2, 3]
    assert [f.source for f in results[1].frames] == [1, 2, 3, 4, None]
    assert np.array_equal(results[1].frames[4].mask, right[4])


def test_one_object_alone_is_the_single_schedule():
    frames, left, _ = two_touching_disks()
    (alone,) = run_joint(trackers(1), frames, [{0: left[0]}])
    single = run_schedule(trackers(1)[0], frames, {0: left[0]})
    assert np.array_equal(alone.masks, single.masks)


def test_bad_arguments():
    frames, left, _ = two_touching_disks()
    with pytest.raises(ValueError, match="coupling"):
        run_joint(trackers(1), frames, [{0: left[0]}], coupling="glue")
    with pytest.raises(ValueError, match="one key-frame dict per tracker"):
        run_joint(trackers(2), frames, [{0: left[0]}])
