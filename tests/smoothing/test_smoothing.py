import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.levelset import band_sdf_from_polygons, extract_contours, kernels, sdf_from_mask
from pfseg.smc import FrameParticles, ParticleHistory, pack_polygons
from pfseg.smoothing import FrameContours, chains, prepared_contour, smooth_history, transition_matrix
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.bases import DeformBasis
from pfseg.tracking.dynamics import GaussMarkovModel

from ..helpers import dice, disk, moving_disk_sequence


def polygons_of(mask):
    return [c[:-1] for c in extract_contours(sdf_from_mask(mask)) if len(c) >= 4]


def test_prepared_contour_area_normals_and_parameter():
    ring = disk((60, 60), 30, 30, 15) & ~disk((60, 60), 30, 30, 6)  # a hole: two polygons
    c = prepared_contour(polygons_of(ring))
    points, normals, s, ds, following, area, centre = c.points, c.normals, c.s, c.ds, c.following, c.area, c.centre
    assert area == pytest.approx(ring.sum(), rel=0.02)
    np.testing.assert_allclose(centre, [30, 30], atol=0.05)
    from pfseg.levelset import closed_length

    assert s[0] == 0 and np.all((s >= 0) & (s < 1))
    assert ds.sum() == pytest.approx(sum(closed_length(p) for p in polygons_of(ring)), rel=1e-9)
    # outward: away from the centre on the outer circle, towards it on the hole's
    radial = (points - 30) / np.hypot(*(points - 30).T)[:, None]
    outer = np.hypot(*(points - 30).T) > 10
    cos = np.sum(normals * radial, axis=1)  # a digital circle's polygon is a little stepped
    assert (cos[outer] > 0.6).all() and cos[outer].mean() > 0.93
    assert (cos[~outer] < -0.6).all() and cos[~outer].mean() < -0.93
    # the longest component comes first, from its top-most vertex
    assert points[0, 0] == pytest.approx(points[outer, 0].min())
    np.testing.assert_array_equal(np.sort(following), np.arange(len(points)))


def frame_of(masks, states, index=1, source=0):
    pts, off, parts = pack_polygons([polygons_of(m) for m in masks])
    return FrameParticles(
        index=index,
        source=source,
        points=pts,
        offsets=off,
        parts=parts,
        states=np.asarray(states, np.float32),
        log_weights=np.zeros(len(masks)),
        ancestors=np.arange(len(masks)),
    )


def test_transition_prefers_the_source_the_target_moved_from():
    """Targets are sources moved by their own translation: each is most probable from its own source."""
    shape = (70, 80)
    sources = [disk(shape, 30, 30, 10), disk(shape, 35, 45, 12), disk(shape, 28, 40, 8)]
    moves = [(2.0, 1.0), (-1.0, 2.0), (1.5, -1.5)]
    targets = [np.roll(np.roll(m, int(dr), 0), int(dc), 1) for m, (dr, dc) in zip(sources, moves)]
    K = 6
    model = GaussMarkovModel(DeformBasis(K, "spline"), ar_coef=0.7, reach=7.0)
    model.add_run(0, [1.0, 1.0] + [0.5] * K, 30.0)
    src = FrameContours(frame_of(sources, np.zeros((3, 2 + K)), index=0, source=None))
    tgt = FrameContours(frame_of(targets, [[int(dr), int(dc)] + [0.0] * K for dr, dc in moves]))
    L = transition_matrix(src, tgt, model, 0)
    assert L.shape == (3, 3)
    assert list(np.argmax(L, axis=0)) == [0, 1, 2]
    # a normal displacement in the state: a disk grown by 2 px is best predicted by a 2 px displacement
    # (deformation noise large here, so the residual decides)
    model.add_run(0, [1.0, 1.0] + [50.0] * K, 30.0)
    grown = FrameContours(
        frame_of([disk(shape, 30, 30, 12)] * 3, [[0, 0] + [2.0] * K, [0, 0] + [0.0] * K, [0, 0] + [4.0] * K])
    )
    L = transition_matrix(FrameContours(frame_of([sources[0]], np.zeros((1, 2 + K)), 0, None)), grown, model, 0)
    assert L[0, 0] > L[0, 1] and L[0, 0] > L[0, 2]


def test_a_steps_own_noise_std_sets_its_velocity_term_and_the_bound_holds():
    """A step the filter drew with a smaller translation noise (an occluded stretch) is scored with it."""
    shape = (60, 60)
    K = 4
    model = GaussMarkovModel(DeformBasis(K, "spline"), ar_coef=0.7, reach=7.0)
    model.add_run(0, [1.0, 1.0] + [0.5] * K, 30.0)
    run_bound = model.log_bound(0)
    src = FrameContours(frame_of([disk(shape, 30, 30, 10)], np.zeros((1, 2 + K)), index=0, source=None))
    tgt = FrameContours(frame_of([disk(shape, 30, 30, 10)] * 2, [[0.0, 0.0] + [0.0] * K, [0.6, 0.0] + [0.0] * K]))
    wide = transition_matrix(src, tgt, model, 0)
    model.std[1] = np.array([0.2, 0.2] + [0.5] * K)
    narrow = transition_matrix(src, tgt, model, 0)
    # the still target's density rises by the ratio of the translation stds; the moved one's falls
    assert narrow[0, 0] - wide[0, 0] == pytest.approx(2 * np.log(1.0 / 0.2), rel=1e-6)
    assert narrow[0, 1] < wide[0, 1]
    assert np.all(narrow <= model.log_bound(0) + 1e-9)
    assert model.log_bound(0) > run_bound


def test_fill_polygons_and_band_sdf_match_the_mask():
    m = disk((40, 44), 20, 22, 12) & ~disk((40, 44), 20, 22, 4)
    m |= disk((40, 44), 5, 38, 3)
    polys = polygons_of(m)
    pts = np.ascontiguousarray(np.vstack(polys))
    starts = np.cumsum([0] + [len(p) for p in polys]).astype(np.int64)
    np.testing.assert_array_equal(kernels.fill_polygons(pts, starts, 40, 44), m)
    sdf = band_sdf_from_polygons(polys, (30, 34), 5.0, origin=(5, 5))
    np.testing.assert_array_equal(sdf < 0, m[5:35, 5:39])
    assert np.abs(sdf).max() == pytest.approx(5.0)


@pytest.fixture(scope="module")
def tracked():
    frames, truth = moving_disk_sequence(n_frames=7, shape=(40, 48), noise=0.05)
    config = load_config(overrides=["tracker.n_particles=16"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        result = run_schedule(tracker, frames, {3: truth[3]})  # a key frame in the middle: two runs
    finally:
        tracker.close()
    return frames, truth, tracker.history, result


def test_chains_follow_the_schedule(tracked):
    _, _, history, _ = tracked
    assert chains(history) == [[3, 2, 1, 0], [3, 4, 5, 6]]


@pytest.mark.parametrize("method", ["ffbsi", "rejection", "mcmc"])
def test_smoothing_a_short_track(tracked, method):
    frames, truth, history, result = tracked
    smoothed = smooth_history(history, frames.shape[1:], {3: truth[3]}, 30, method, np.random.default_rng(0))
    assert smoothed.masks.shape == truth.shape and smoothed.probability.dtype == np.uint8
    np.testing.assert_array_equal(smoothed.masks[3], truth[3])
    for t in range(7):
        assert dice(smoothed.masks[t], truth[t]) > 0.9
        assert dice(smoothed.masks[t], result.masks[t]) > 0.9
    assert all(f["distinct"] >= 1 for f in smoothed.frames)
    again = smooth_history(history, frames.shape[1:], {3: truth[3]}, 30, method, np.random.default_rng(0))
    np.testing.assert_array_equal(again.masks, smoothed.masks)


def test_history_keeps_its_model_through_save_and_load(tracked, tmp_path):
    _, _, history, _ = tracked
    history.save(tmp_path / "p.npz")
    loaded = ParticleHistory.load(tmp_path / "p.npz")
    assert loaded.model == history.model and loaded.model["basis"] == "deform"
    assert sorted(loaded.frames) == sorted(history.frames)
    with pytest.raises(ValueError, match="transition model"):
        smooth_history(ParticleHistory(frames=loaded.frames), (40, 48), {3: None})
