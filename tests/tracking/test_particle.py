import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.tracking import TRACKERS, assess, run_schedule
from pfseg.tracking.particle import distinct_modes

from ..helpers import dice, disk, moving_disk_sequence

PF_METHODS = ["deform_pfmt", "affine_pfmt", "condensation"]


def track(method, frames, truth, seed=0, extra=()):
    config = load_config(overrides=[f"tracker.method={method}", "tracker.n_particles=16", *extra])
    tracker = TRACKERS[method](config, np.random.default_rng(seed))
    try:
        return tracker, run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()


@pytest.fixture(scope="module")
def sequence():
    return moving_disk_sequence(n_frames=6, shape=(40, 48), noise=0.05)


@pytest.mark.parametrize("method", PF_METHODS)
def test_each_method_tracks_a_tiny_sequence(method, sequence):
    frames, truth = sequence
    tracker, result = track(method, frames, truth)
    scores = [dice(m, t) for m, t in zip(result.masks, truth)]
    assert min(scores) > (0.9 if method != "condensation" else 0.75), scores
    extra = result.frames[3].extra
    assert 1.0 <= extra["ess"] <= 16 and extra["modes"] >= 1
    assert result.frames[3].probability.dtype == np.uint8 and result.frames[3].probability.max() == 255


@pytest.mark.parametrize("method", PF_METHODS)
def test_same_seed_same_masks_other_seed_other_particles(method, sequence):
    frames, truth = sequence
    t1, a = track(method, frames, truth, seed=3)
    t2, b = track(method, frames, truth, seed=3)
    assert np.array_equal(a.masks, b.masks)
    np.testing.assert_array_equal(t1.history.frames[4].states, t2.history.frames[4].states)
    t3, _ = track(method, frames, truth, seed=4)
    assert not np.array_equal(t1.history.frames[4].states, t3.history.frames[4].states)


def test_parallel_and_serial_mode_tracking_agree(sequence):
    frames, truth = sequence
    _, a = track("deform_pfmt", frames, truth, extra=["tracker.workers=1"])
    _, b = track("deform_pfmt", frames, truth, extra=["tracker.workers=2"])
    assert np.array_equal(a.masks, b.masks)


def test_history_holds_what_the_smoother_needs(sequence):
    frames, truth = sequence
    tracker, _ = track("deform_pfmt", frames, truth)
    h = tracker.history
    assert sorted(h.frames) == list(range(6))
    f = h.frames[2]
    assert f.states.shape == (16, 10) and f.log_weights.shape == (16,) and f.ancestors.shape == (16,)
    assert f.source == 1 and h.frames[0].source is None and (h.frames[0].ancestors == -1).all()
    assert (0 <= f.ancestors).all() and (f.ancestors < 16).all()
    polys = f.polygons(0)
    assert len(polys) == 1 and len(polys[0]) > 20


def test_middle_key_frame_runs_both_ways(sequence):
    frames, truth = sequence
    config = load_config(overrides=["tracker.n_particles=8"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    result = run_schedule(tracker, frames, {3: truth[3]})
    tracker.close()
    assert [f.source for f in result.frames] == [1, 2, 3, None, 3, 4]
    assert min(dice(m, t) for m, t in zip(result.masks, truth)) > 0.9
    assert tracker.history.frames[1].source == 2


def test_distinct_modes_counts_groups():
    a = np.zeros((10, 10), bool)
    a[2:6, 2:6] = True
    b = np.zeros((10, 10), bool)
    b[5:9, 5:9] = True
    masks = np.stack([a, a, b, a])
    assert distinct_modes(masks, np.array([0.3, 0.3, 0.3, 0.1])) == 2
    assert distinct_modes(masks, np.array([0.5, 0.49, 0.01, 0.0])) == 1
    # level sets (negative inside) give the same groups
    phis = np.where(masks, -1.0, 1.0)
    assert distinct_modes(phis, np.array([0.3, 0.3, 0.3, 0.1]), areas=masks.sum(axis=(1, 2))) == 2


def test_quality_flags_drift(sequence):
    frames, truth = sequence
    _, result = track("deform_pfmt", frames, truth)
    assess(result.frames, 16)
    assert all(not f.extra["suspect"] for f in result.frames)
    assert all(0.5 <= f.extra["confidence"] <= 1 for f in result.frames)
    result.frames[4].mask = np.zeros_like(result.frames[4].mask)
    assess(result.frames, 16)
    assert result.frames[4].extra["suspect"] and "region lost" in result.frames[4].extra["suspect_reasons"]
    assert result.frames[4].extra["confidence"] == 0.0
    # a leak that comes on slowly (no step above 40 %) is flagged once the area is far from the key frame's
    key_area = result.frames[0].area
    for t, f in enumerate(result.frames[1:], start=1):
        leak = np.zeros_like(f.mask)
        leak.flat[: int(key_area * (1 + 0.2 * t))] = True
        f.mask = leak  # a result keeps its mask as a patch: a new one is assigned, not written into
        f.extra["evidence_weight"] = 1.0
        f.extra["shape_from_key"] = 0.5  # the leak does not keep the key's shape
    assess(result.frames, 16)
    flags = [("area far from the key frame's" in f.extra["suspect_reasons"]) for f in result.frames]
    assert flags == [False, False, False, True, True, True] and not result.frames[2].extra["suspect"]
    # the same growth keeping the key's shape is the object's own (a scale or viewpoint change)
    for f in result.frames[1:]:
        f.extra["shape_from_key"] = 0.05
    assess(result.frames, 16)
    assert not any(f.extra["suspect"] for f in result.frames)
    # and every frame of a run whose key frame gave little evidence
    for f in result.frames[1:]:
        f.extra["evidence_weight"] = 0.2
    assess(result.frames, 16)
    assert all("weak evidence: the contour follows the prior" in f.extra["suspect_reasons"] for f in result.frames[1:])
    assert max(f.extra["confidence"] for f in result.frames[1:]) <= 0.2
    # a poor fit (an outlier frame) counts when the shape is off the key's too; a collapsed ESS lowers the
    # confidence but does not flag
    for f in result.frames[1:]:
        f.mask = result.frames[0].mask.copy()
        f.extra.update(
            evidence_weight=1.0,
            shape_from_key=0.05,
            ess=0.5,
            region_per_length=3.0 * result.frames[0].extra["region_per_length"],
        )
    assess(result.frames, 16)
    assert not any(f.extra["suspect"] for f in result.frames)
    assert all(f.extra["confidence"] < 0.1 for f in result.frames[1:])
    result.frames[3].extra["shape_from_key"] = 0.5
    assess(result.frames, 16)
    assert result.frames[3].extra["suspect_reasons"] == ["low likelihood"]


def test_css_proposal_tracks_a_tiny_sequence_reproducibly(sequence):
    """proposal: css runs end to end (samples optimised, minima merged and weighed, their mixture) and is seeded."""
    frames, truth = sequence
    extra = ("tracker.proposal=css", "tracker.css_scale=2", "tracker.css_max_modes=2")
    tracker, result = track("deform_pfmt", frames, truth, extra=extra)
    assert min(dice(m, t) for m, t in zip(result.masks, truth)) > 0.8
    assert "css" in tracker.timer.seconds and "resample" not in tracker.timer.seconds
    _, again = track("deform_pfmt", frames, truth, extra=extra)
    np.testing.assert_array_equal(result.masks, again.masks)
    # the stored weights are a minimum's mass shared among its particles; pruned minima weigh nothing
    for f in tracker.history.frames.values():
        lw = np.asarray(f.log_weights)
        assert not np.isnan(lw).any() and np.isfinite(lw).any()
        assert np.isclose(np.exp(lw - np.logaddexp.reduce(lw)).sum(), 1.0)


def test_area_preserving_mean_keeps_the_particles_size():
    from pfseg.levelset import area_preserving, sdf_from_mask

    from ..helpers import disk

    shape = (60, 60)
    # particles that disagree in position: the plain mean SDF erodes their region
    phis = np.stack([sdf_from_mask(disk(shape, 30 + dr, 30 + dc, 8)) for dr, dc in ((-5, 0), (5, 0), (0, -5), (0, 5))])
    W = np.full(4, 0.25)
    mean = (W[:, None, None] * phis).sum(axis=0)
    areas = (phis < 0).sum(axis=(1, 2))
    assert (mean < 0).sum() < 0.85 * areas.mean()
    kept = area_preserving(mean, float(W @ areas))
    assert (kept < 0).sum() == int(round(W @ areas))
    # particles that agree: the shift is a fraction of a pixel and the region the same
    same = np.stack([sdf_from_mask(disk(shape, 30, 30, 8))] * 3)
    shifted = area_preserving(same.mean(axis=0), float((same[0] < 0).sum()))
    assert np.array_equal(shifted < 0, same[0] < 0) and np.abs(shifted - same[0]).max() < 0.5
    assert not (area_preserving(mean, 0.0) < 0).any() and (area_preserving(mean, mean.size) < 0).all()


def test_without_evidence_the_track_keeps_the_outline():
    """Pure noise (no contrast at all): the contour follows the prior, it neither shrinks away nor leaks."""
    rr, cc = np.mgrid[:70, :70]
    ellipse = ((rr - 35) / 22.0) ** 2 + ((cc - 35) / 9.0) ** 2 <= 1
    rng = np.random.default_rng(3)
    frames = np.clip(0.5 + rng.normal(0, 0.15, (12, 70, 70)), 0, 1)
    _, result = track("deform_pfmt", frames, np.stack([ellipse] * 12))
    areas = result.masks.sum(axis=(1, 2))
    assert result.frames[0].extra["evidence_weight"] < 0.05
    assert areas.min() > 0.8 * ellipse.sum() and areas.max() < 1.25 * ellipse.sum(), areas
    assert dice(result.masks[3], ellipse) > 0.8  # later frames drift as the dynamics allow: nothing holds them
    # the full-weight energy (the previous default) on the same frames is what loses it
    _, full = track("deform_pfmt", frames, np.stack([ellipse] * 12), extra=("energy.evidence=full",))
    full_areas = full.masks.sum(axis=(1, 2))
    assert full_areas.min() < 0.8 * ellipse.sum() or full_areas.max() > 1.25 * ellipse.sum(), full_areas


def occluder_sequence(noise=0.08, seed=0):
    """A dark disk moving right under a bright bar wider than itself (columns 40-57), noisy background."""
    rng = np.random.default_rng(seed)
    shape = (50, 96)
    truth = np.stack([disk(shape, 25, 14 + 2.0 * t, 7) for t in range(18)])
    clean = np.where(truth, 0.3, 0.5)
    clean[:, :, 40:58] = 0.85
    return np.clip(clean + rng.normal(0, noise, clean.shape), 0, 1), truth


def test_an_occluder_hides_part_of_the_object_without_taking_it_away():
    """Frames 8-15 hide a growing part of the disk: the hidden part follows the prior, not the bar's edge."""
    frames, truth = occluder_sequence()
    _, result = track("deform_pfmt", frames, truth)
    hidden = [dice(m, t) for m, t in zip(result.masks[8:16], truth[8:16])]
    assert np.mean(hidden) > 0.85 and min(hidden) > 0.75, hidden
    assert max(result.frames[t].extra["hidden_share"] for t in range(8, 16)) > 0.7
    # counted as they are, the bar's pixels (nearer the background's mean) push the contour out of it
    _, plain = track("deform_pfmt", frames, truth, extra=("energy.occlusion=none",))
    assert np.mean([dice(m, t) for m, t in zip(plain.masks[8:16], truth[8:16])]) < np.mean(hidden) - 0.1


def turning_behind_a_bar(seed=0):
    """A dark disk that goes under a wide bright bar moving right and comes out 30 px lower: it turned while hidden."""
    rng = np.random.default_rng(seed)
    shape = (90, 110)
    rows, cols, r, c = [], [], 18.0, 12.0
    for _ in range(40):
        rows.append(r)
        cols.append(c)
        hidden = 44 <= c <= 66
        r, c = r + (4.0 if hidden else 0.0), c + 2.0
    truth = np.stack([disk(shape, rr, cc, 7) for rr, cc in zip(rows, cols)])
    clean = np.where(truth, 0.3, 0.5)
    clean[:, :, 32:78] = 0.85
    return np.clip(clean + rng.normal(0, 0.06, clean.shape), 0, 1), truth


def with_and_without(frames, truth, start, monkeypatch, name, value):
    """Per-frame Dice from ``start`` on of the defaults, and with ``pfseg.tracking.particle.<name>`` set to ``value``."""
    import pfseg.tracking.particle as particle

    _, result = track("deform_pfmt", frames, truth)
    monkeypatch.setattr(particle, name, value)
    _, other = track("deform_pfmt", frames, truth)
    return (
        [dice(m, t) for m, t in zip(result.masks[start:], truth[start:])],
        [dice(m, t) for m, t in zip(other.masks[start:], truth[start:])],
    )


def test_an_object_that_turned_behind_an_occluder_is_found_where_it_comes_out(monkeypatch):
    # from frame 34 the disk is half out of the bar (and of the 4 px around it that count as hidden too);
    # 30 px below where the cloud expects it, it is found within a few frames; without the search the cloud
    # stays behind the bar, on the path it was on when the bar hid it
    out, lost = with_and_without(*turning_behind_a_bar(), 37, monkeypatch, "REDETECT_HIDDEN", 2.0)
    assert min(out) > 0.85, out
    assert np.mean(lost) < 0.3


def bouncing_off_the_edge(seed=0):
    """A small dark disk moving left at 6 px/frame that bounces off the frame's left edge."""
    rng = np.random.default_rng(seed)
    shape = (40, 90)
    cols, c, v = [], 50.0, -6.0
    for _ in range(16):
        cols.append(c)
        if c + v < 8:  # reflected at the edge, as the robust benchmark's paths are
            v = -v
        c += v
    truth = np.stack([disk(shape, 20, cc, 7) for cc in cols])
    clean = np.where(truth, 0.3, 0.6)
    return np.clip(clean + rng.normal(0, 0.06, clean.shape), 0, 1), truth


def test_a_track_that_slips_off_the_object_searches_for_it(monkeypatch):
    """The turn puts the predicted contour 12 px off, past the edge: the estimate shrinks, the next step searches."""
    # SHAPE_SUSPECT infinite: never counts as slipped
    after, lost = with_and_without(*bouncing_off_the_edge(), 11, monkeypatch, "SHAPE_SUSPECT", np.inf)
    assert min(after) > 0.8, after
    assert np.mean(lost) < 0.3
