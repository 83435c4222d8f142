"""Landmark shape models: NSSA and ASM on sequences whose shape dynamics are known."""

import numpy as np
import pytest

from benchmarks.shape_activity import FLUCTUATING, _ar1, fourier_shapes, make_sequence
from pfseg.sysid.shapes import fit_asm, fit_nssa, jumps, preshapes, shape_models


def velocity_sequence(rho, seed, frames=150, speed=0.003):
    """Shapes whose Fourier coefficients move with an AR(1) velocity of coefficient ``rho`` and nothing else."""
    rng = np.random.default_rng(seed)
    coef = {k: np.cumsum(_ar1(rng, frames, rho, speed)) for k in FLUCTUATING}
    return fourier_shapes(coef)


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_nssa_recovers_a_known_ar_shape_velocity(rho):
    """The velocity's AR coefficient comes back on the strongest PCA coefficients, and the error ratio follows it.

    Keeping the last shape (ASM's prediction of a wandering shape) errs by
    the velocity; continuing the velocity errs by its innovation: the
    ratio is about 1 / (1 - rho^2).
    """
    z = preshapes(velocity_sequence(rho, 0, frames=400))
    nssa = fit_nssa(z)
    top = nssa.ar.phi[np.argsort(-nssa.coefficients.var(axis=0))[:6]]
    # least squares on 400 frames: a standard error of sqrt((1 - rho^2) / 400) <= 0.043 each
    np.testing.assert_allclose(top, rho, atol=0.15)
    assert abs(top.mean() - rho) < 0.06
    assert nssa.captured > 0.99  # 5 complex harmonics: 10 real dimensions, what the PCA holds
    ratio = fit_asm(z).error / nssa.error
    assert 0.6 < ratio * (1 - rho**2) < 1.4, ratio


def test_nssa_is_far_better_under_a_drift_and_close_on_a_stationary_shape():
    drifting = [shape_models(make_sequence("drifting", s)[0])["asm_over_nssa"] for s in range(3)]
    stationary = [shape_models(make_sequence("stationary", s)[0])["asm_over_nssa"] for s in range(3)]
    assert min(drifting) > 2.5 and np.mean(drifting) > 4, drifting
    assert all(0.5 < r < 2 for r in stationary), stationary


def test_a_drift_alone_gains_5x_and_a_fluctuation_takes_the_gain_away():
    """Development seeds: the drift with nothing else moving, then the same drift under a growing fluctuation."""
    alone = [shape_models(make_sequence("drift_alone", s)[0])["asm_over_nssa"] for s in range(3)]
    assert min(alone) > 5, alone
    ratios = [shape_models(make_sequence("drift_alone", 0, scale=c)[0])["asm_over_nssa"] for c in (0.0, 0.05, 1.0)]
    assert ratios[0] > ratios[1] > ratios[2] and ratios[2] < 1.2, ratios


def test_the_sweep_scales_the_fluctuation_of_one_and_the_same_drift():
    """Scale 0 is drift_alone; scale 1 differs from it by the stationary kind's fluctuation only."""
    alone, params = make_sequence("drift_alone", 7)
    np.testing.assert_array_equal(make_sequence("drift_alone", 7, scale=0.0)[0], alone)
    noisy, noisy_params = make_sequence("drifting_noisy", 7)
    np.testing.assert_array_equal(make_sequence("drift_alone", 7, scale=1.0)[0], noisy)
    assert params["fluctuation_over_innovation"] == 0 < noisy_params["fluctuation_over_innovation"]
    assert params["drift_persistence"] == noisy_params["drift_persistence"]


def test_errors_do_not_depend_on_pose_or_size():
    points, _ = make_sequence("stationary", 4)
    r = shape_models(points)
    turn = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    moved = shape_models(3.0 * points @ turn.T + np.array([40.0, -12.0]))
    for name in ("asm", "nssa"):
        assert moved[name]["error"] == pytest.approx(r[name]["error"], rel=1e-9)


def test_a_change_of_motion_shows_as_a_jump_of_the_nssa_error():
    """The shape moves one way, then from frame 60 another: NSSA's error jumps there."""
    rng = np.random.default_rng(2)
    frames = 120
    coef = {}
    for k in FLUCTUATING:
        v = np.where(np.arange(frames) < 60, 1.0, -1.0) * 0.004 * np.exp(1j * rng.uniform(0, 2 * np.pi))
        coef[k] = np.cumsum(v + (rng.normal(size=frames) + 1j * rng.normal(size=frames)) * 1e-4)
    r = shape_models(fourier_shapes(coef))
    assert r["nssa"]["jumps"] and all(abs(j - 60) <= 1 for j in r["nssa"]["jumps"]), r["nssa"]["jumps"]
    assert jumps(np.ones(10)) == []


def test_shape_models_report_and_validation():
    points, _ = make_sequence("drifting", 1, frames=30)
    assert set(shape_models(points, "asm")) == {"asm", "landmarks", "error_definition"}
    both = shape_models(points)
    assert both["asm_over_nssa"] == pytest.approx(both["asm"]["error"] / both["nssa"]["error"])
    assert len(both["nssa"]["per_frame"]) == 29 and both["nssa"]["pca_dim"] == 10
    with pytest.raises(ValueError, match="model must be"):
        shape_models(points, "pca")
    with pytest.raises(ValueError, match="at least 4 frames"):
        shape_models(points[:3])
    with pytest.raises(ValueError, match="points must be"):
        preshapes(points[..., 0])
