import numpy as np
import pytest

from pfseg.config import load_config
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.jump import (
    ABSENT,
    LIT,
    MODES,
    OUTLIER,
    SEEN,
    SWITCH_PRIOR,
    ModeLevels,
    Switching,
    mode_costs,
    predictive,
)

from ..helpers import moving_disk_sequence


def test_switching_rows_are_distributions_and_modes_left_out_are_never_entered():
    full = Switching.of(MODES)
    np.testing.assert_allclose(np.exp(full.log_p).sum(axis=1), 1.0)
    assert np.exp(full.log_p[SEEN, ABSENT]) == pytest.approx(SWITCH_PRIOR)
    assert np.exp(full.log_p[SEEN, SEEN]) == pytest.approx(1 - 3 * SWITCH_PRIOR)
    two = Switching.of(("seen", "absent"))
    assert np.isneginf(two.log_p[[SEEN, ABSENT]][:, [LIT, OUTLIER]]).all() and two.switching
    np.testing.assert_allclose(np.exp(two.log_p).sum(axis=1), 1.0)
    assert not Switching.of(("seen",)).switching
    with pytest.raises(ValueError, match="include seen"):
        Switching.of(("absent",))


def test_predictive_is_the_sum_over_modes_and_the_posterior_its_normalised_terms():
    switching = Switching.of(MODES)
    P = np.exp(switching.log_p)
    previous = np.array([SEEN, ABSENT, OUTLIER, SEEN])
    seen, carried = np.array([10.0, 30.0, 12.0, 50.0]), np.array([1.0, 0.0, 2.0, 5.0])
    levels, scale = ModeLevels(absent=25.0, outlier=40.0), 4.0
    costs = mode_costs(seen, carried, levels)
    np.testing.assert_allclose(costs[:, ABSENT], 25.0 + carried)
    np.testing.assert_allclose(costs[:, OUTLIER], 40.0 + carried)
    post = predictive(previous, costs, switching, scale)
    for i, a in enumerate(previous):  # by hand: P(b | a) exp(-c_b / scale)
        terms = P[a] * np.exp(-np.array([seen[i], np.inf, 25.0 + carried[i], 40.0 + carried[i]]) / scale)
        assert post.log_increment[i] == pytest.approx(np.log(terms.sum()))
        np.testing.assert_allclose(post.probabilities[i], terms / terms.sum())
    W = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(post.shares(W), W @ post.probabilities)
    with pytest.raises(ValueError, match="one row per particle"):
        predictive(previous[:2], costs, switching, scale)
    with pytest.raises(ValueError, match="one entry per particle"):
        mode_costs(seen[:2], carried, levels)


def test_drawn_modes_follow_the_posterior():
    switching = Switching.of(MODES)
    n = 20000
    costs = mode_costs(np.full(n, 10.0), np.zeros(n), ModeLevels(11.0, 12.0))
    post = predictive(np.zeros(n, int), costs, switching, 1.0)
    drawn = post.drawn(np.random.default_rng(0))
    freq = np.bincount(drawn, minlength=len(MODES)) / n
    # 4 binomial standard errors
    np.testing.assert_allclose(freq, post.probabilities[0], atol=4 * np.sqrt(0.25 / n))


@pytest.fixture(scope="module")
def vanishing():
    """A disk for 7 frames, then frames of noise alone."""
    frames, truth = moving_disk_sequence(n_frames=10, shape=(48, 56), noise=0.15, radius=8.0)
    rng = np.random.default_rng(1)
    frames, truth = frames.copy(), truth.copy()
    for t in range(7, 10):
        frames[t] = rng.normal(np.median(frames[0]), 0.15, frames[t].shape)
        truth[t] = False
    return frames, truth


def _track(frames, truth, modes):
    config = load_config(overrides=["tracker.n_particles=16", f"tracker.frame_modes={modes}"])
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        return tracker, run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()


@pytest.mark.parametrize("modes", ["absent", "jump"])
def test_frames_with_no_object_are_absent_and_empty_and_the_rest_seen(vanishing, modes):
    frames, truth = vanishing
    tracker, result = _track(frames, truth, modes)
    shares = [f.extra["frame_modes"] for f in result.frames[1:]]
    assert all(s["seen"] + s["lit"] > 0.9 for s in shares[:6]), shares
    assert all(s["absent"] > 0.9 for s in shares[7:]), shares
    assert all(sum(s.values()) == pytest.approx(1.0, abs=1e-3) for s in shares)
    assert not result.masks[8:].any() and result.masks[6].sum() > 150
    # the history holds what each particle said the frame shows: an absent particle has no contour
    last = tracker.history.frames[9]
    assert all(len(last.polygons(i)) == 0 for i in range(16))


def test_seen_alone_reports_no_modes(vanishing):
    frames, truth = vanishing
    _, result = _track(frames[:4], truth[:4], "seen")
    assert all("frame_modes" not in f.extra for f in result.frames)


def test_absent_frames_are_not_flagged_when_sure_and_outlier_frames_are():
    from pfseg.tracking import assess
    from pfseg.tracking.frame_result import FrameResult

    mask = np.zeros((20, 20), bool)
    mask[5:12, 5:12] = True
    shares = [None, (0.0, 0.0, 0.95, 0.05), (0.1, 0.0, 0.6, 0.3), (0.2, 0.0, 0.1, 0.7), (0.5, 0.5, 0.0, 0.0)]
    results = []
    for t, s in enumerate(shares):
        extra = {"ess": 10.0, "region_per_length": 1.0, "shape_from_key": 0.0}
        if s is not None:
            extra["frame_modes"] = dict(zip(MODES, s))
        empty = s is not None and s[ABSENT] > 0.5
        m = np.zeros_like(mask) if empty else mask
        results.append(FrameResult(t, m, 0.0, t == 0, source=0 if t else None, extra=extra))
    assess(results, 16)
    sure, unsure, outlier, seen = (r.extra for r in results[1:])
    assert not sure["suspect"] and sure["confidence"] == pytest.approx(0.95)
    assert unsure["suspect"] and "absent" in unsure["suspect_reasons"][0]
    assert outlier["suspect"] and any("outlier" in r for r in outlier["suspect_reasons"])
    assert outlier["confidence"] == pytest.approx(0.3)
    assert not seen["suspect"]


def test_the_report_page_plots_the_mode_shares():
    from pfseg.io.html_report import PageInputs, page

    from ..io.test_html_report import Page

    frames, masks = np.zeros((3, 20, 20)), np.zeros((3, 20, 20), bool)
    rows = [{"index": 0, "area_px": 0}] + [
        {"index": t, "area_px": 0, "frame_modes": {"seen": 0.5, "absent": 0.5, "outlier": 0.0}} for t in (1, 2)
    ]
    parsed = Page(page(PageInputs({"stage": "track", "frames": rows, "status": "complete"}, frames, masks), "m"))
    assert "frame_modes" in parsed.quantities


def test_the_smoother_reads_absent_frames_as_empty(vanishing):
    from pfseg.smoothing.smoother import smooth_history

    frames, truth = vanishing
    tracker, result = _track(frames, truth, "absent")
    smoothed = smooth_history(tracker.history, frames.shape[1:], {0: truth[0]}, 20, rng=np.random.default_rng(0))
    assert not smoothed.masks[8:].any() and smoothed.masks[6].sum() > 150


def test_a_dimming_object_is_tracked_as_lit_where_seen_loses_it():
    frames, truth = moving_disk_sequence(n_frames=8, shape=(48, 56), noise=0.05, radius=8.0)
    frames = frames * np.linspace(1.0, 0.5, 8)[:, None, None]  # the light fades to half
    dice = {}
    for modes in ("lit", "seen"):
        _, result = _track(frames, truth, modes)
        dice[modes] = [2 * (m & t).sum() / (m.sum() + t.sum()) for m, t in zip(result.masks, truth)]
        if modes == "lit":
            assert all(f.extra["frame_modes"]["lit"] > 0.5 for f in result.frames[2:])
    assert min(dice["lit"][2:]) > 0.9 and dice["seen"][-1] < 0.8, dice


def test_a_frame_whose_whole_light_jumps_is_lit_and_the_object_kept():
    # the jump takes most pixels beyond what the key frame showed, so the seen frame holds them: held, they are
    # no evidence for any mode, and every mode pays them (the lit frame explains them, the others cannot);
    # before, absent paid nothing for them and the frame after the jump was lost
    frames, truth = moving_disk_sequence(n_frames=8, shape=(48, 56), noise=0.05, radius=8.0)
    frames = frames.copy()
    frames[4] = 0.6 * frames[4] - 0.1
    _, result = _track(frames, truth, "lit")
    jump = result.frames[4].extra["frame_modes"]
    dice = [2 * (m & t).sum() / (m.sum() + t.sum()) for m, t in zip(result.masks, truth)]
    assert jump["lit"] > 0.5 and min(dice[4:]) > 0.8, (jump, dice)
