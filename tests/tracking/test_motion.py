import numpy as np
import pytest

from pfseg.tracking.motion import HISTORY, MAX_AREA_CHANGE, MAX_HIDDEN, Persistence


def run(centres, hidden=None):
    p = Persistence()
    for t, c in enumerate(centres):
        p = p.updated(c, 0.0 if hidden is None else hidden[t], 100.0)
    return p


def test_a_steady_motion_seen_through_jitter_is_persistent():
    rng = np.random.default_rng(0)
    t = np.arange(40)[:, None]
    centres = np.hstack([20 + 0.7 * t, 30 + 1.9 * t]) + rng.normal(0, 0.3, (40, 2))  # 2 px/frame, 0.3 px jitter
    a = run(centres).coefficient(0.7, 1.0)
    assert a > 0.95
    # one-frame velocities would read about 0.86 here (the jitter's bias the two-frame displacements avoid)
    v = np.diff(centres, axis=0)
    assert (v[1:] * v[:-1]).sum() / (v[:-1] ** 2).sum() < 0.9


def test_jitter_in_place_is_not_persistent_and_little_data_keeps_the_prior():
    rng = np.random.default_rng(1)
    jitter = 40 + rng.normal(0, 1.5, (60, 2))
    assert run(jitter).coefficient(0.7, 1.0) < 0.4
    assert run(jitter[:3]).coefficient(0.7, 1.0) == pytest.approx(0.7)  # no two-frame pairs yet
    assert Persistence().coefficient(0.7, 1.0) == pytest.approx(0.7)
    still = np.full((30, 2), 12.0)  # no motion at all: no evidence either way
    assert run(still).coefficient(0.7, 1.0) == pytest.approx(0.7)


def test_hidden_or_lost_frames_break_the_chain():
    t = np.arange(12)[:, None]
    centres = np.hstack([10 + 2.0 * t, 10 + 0.0 * t])
    hidden = np.zeros(12)
    hidden[5] = MAX_HIDDEN + 0.1
    seen = run(centres)
    broken = run(centres, hidden)
    assert broken.sxx < seen.sxx and len(broken.centres) == min(HISTORY, 12 - 6)
    assert run([*centres[:4], None]).centres == ()


def test_a_change_of_region_is_not_motion():
    """A look-alike glued on doubles the area and drags the centroid: that step is not measured."""
    t = np.arange(12)[:, None]
    centres = np.hstack([10 + 2.0 * t, 10 + 0.0 * t])
    p = Persistence()
    for c in centres[:8]:
        p = p.updated(c, 0.0, 100.0)
    steady = p
    p = p.updated(centres[8] + np.array([0.0, 15.0]), 0.0, 200.0)  # the glued neighbour's centroid jump
    assert p.sxx == steady.sxx and len(p.centres) == 1
    assert p.updated(centres[9], 0.0, 200.0 * (1 + MAX_AREA_CHANGE / 2)).area > 0


def test_innovation_std_is_measured_from_a_smooth_track_and_bounded_by_the_prior():
    rng = np.random.default_rng(3)
    # a velocity that wanders by 0.2 px/frame per frame, seen with 0.1 px jitter
    v = np.cumsum(rng.normal(0, 0.2, (80, 2)), axis=0) + [1.0, 2.0]
    centres = np.cumsum(v, axis=0) + rng.normal(0, 0.1, (80, 2))
    p = run(centres)
    a = p.coefficient(0.7, 1.0)
    std = p.innovation_std(a, 1.0)
    assert 0.15 < std < 0.5  # an upper estimate (the jitter adds to it), far below the configured 1 px
    # a turn at the frame's edge is one large residual: the median keeps the typical size
    turned = centres.copy()
    turned[60:] = turned[59] - (turned[60:] - turned[59])
    assert run(turned).innovation_std(a, 1.0) < 0.6
    # without data, or with a wilder motion than configured, the configured noise
    assert Persistence().innovation_std(0.9, 1.0) == pytest.approx(1.0)
    wild = np.cumsum(rng.normal(0, 3.0, (40, 2)), axis=0)
    assert run(wild).innovation_std(0.5, 1.0) == pytest.approx(1.0)
