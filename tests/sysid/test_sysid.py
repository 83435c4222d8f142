"""System identification on mask sequences whose deformation is known: harmonics 2..kmax, AR(1) velocities."""

import numpy as np
import pytest

from benchmarks.sysid_recovery import star_masks
from pfseg.sysid import effective_dimension, identify, k_from_fmin
from pfseg.sysid.contours import contour_sequence, deformation_signal
from pfseg.sysid.dynamics import fit_ar

from ..helpers import disk


def test_worked_example_of_the_sources():
    assert k_from_fmin(0.0332, 178) == 12
    assert k_from_fmin(0.0, 178) == 0 and k_from_fmin(3 / 100, 100) == 6


def test_k_of_a_known_spectrum():
    """A signal with power exactly on harmonics 1..4 and a 1 % floor: K = 8 at residual 0.05."""
    rng = np.random.default_rng(0)
    M, T = 128, 30
    theta = 2 * np.pi * np.arange(M) / M
    sig = np.array([sum(np.cos(k * theta + rng.uniform(0, 6.3)) for k in range(1, 5)) for _ in range(T)])
    sig += rng.normal(0, 0.1 * np.sqrt(2 / M) * 2, sig.shape)
    K, f_min, freq, power = effective_dimension(sig, 0.05)
    assert K == 8 and f_min == pytest.approx(4 / M)
    assert freq[0] == 0 and len(freq) == M // 2 + 1 and power[1:5].sum() > 0.95 * power.sum()


def test_fit_ar_recovers_an_ar1_coefficient():
    rng = np.random.default_rng(1)
    x = np.zeros(400, complex)
    for t in range(1, 400):
        x[t] = 0.6 * x[t - 1] + rng.normal() + 1j * rng.normal()
    fit = fit_ar(x, 3)
    assert fit["order"] == 1 and fit["coefficients"][0] == pytest.approx(0.6, abs=0.06)
    assert fit["noise_var"] == pytest.approx(2.0, rel=0.15)


@pytest.fixture(scope="module")
def identified():
    cases = {}
    for kmax in (3, 5, 8):
        for phi in (0.3, 0.7):
            cases[(kmax, phi)] = identify(star_masks(50, kmax, phi, seed=kmax), residual=0.05)
    return cases


@pytest.mark.parametrize("kmax", [3, 5, 8])
@pytest.mark.parametrize("phi", [0.3, 0.7])
def test_recovers_k_and_the_ar1_coefficient(identified, kmax, phi):
    out = identified[(kmax, phi)]
    assert abs(out["K"] - 2 * kmax) <= 2, out["K"]
    strongest = [m for m in out["ar"] if 2 <= m["harmonic"] <= kmax][:2]
    assert strongest and all(abs(m["coefficients"][0] - phi) <= 0.2 for m in strongest), strongest
    assert out["changes"] == []  # stationary: no change found
    assert out["M"] >= 64 and out["psd"]["freq"][0] == 0 and len(out["psd"]["power"]) == out["M"] // 2 + 1


def test_ranks_sequences_by_k(identified):
    for phi in (0.3, 0.7):
        ks = [identified[(kmax, phi)]["K"] for kmax in (3, 5, 8)]
        assert ks == sorted(ks) and len(set(ks)) == 3, ks


def test_a_change_half_way_is_found_within_a_few_frames():
    out = identify(star_masks(80, 3, 0.5, seed=1, switch=(40, 8)), residual=0.05, window=16)
    assert len(out["changes"]) == 1 and abs(out["changes"][0] - 40) <= 4, out["changes"]
    before = [w["K"] for w in out["windows"] if w["end"] <= 40]
    after = [w["K"] for w in out["windows"] if w["start"] >= 40]
    assert max(before) < min(after)


def test_translation_is_removed_and_reported():
    masks = np.array([disk((120, 140), 50 + 0.5 * t, 50 + 1.5 * t, 25) for t in range(12)])
    seq = contour_sequence(masks, 128)
    np.testing.assert_allclose(np.diff(seq.centroids, axis=0), [[0.5, 1.5]] * 11, atol=0.05)
    v = deformation_signal(seq)
    assert np.sqrt(np.mean(v**2)) < 0.25  # a moving disk does not deform (but for its digital outline)
    out = identify(masks, M=128)
    np.testing.assert_allclose(out["translation"]["mean_velocity_px"], [0.5, 1.5], atol=0.05)
    assert out["M"] == 128 and out["M_source"] == "given"


def test_a_growing_disk_is_a_normal_deformation_at_frequency_zero():
    masks = np.array([disk((120, 120), 60, 60, 20 + t) for t in range(10)])
    v = deformation_signal(contour_sequence(masks, 128))
    np.testing.assert_allclose(v.mean(axis=1), 1.0, atol=0.15)  # outward, one pixel per frame (digital disks)
    v_c = deformation_signal(contour_sequence(masks, 128), "complex")
    assert np.iscomplexobj(v_c) and np.abs(v_c).mean() == pytest.approx(1.0, abs=0.05)


def test_validation():
    with pytest.raises(ValueError, match="T >= 3"):
        identify(np.zeros((2, 10, 10), bool))
    masks = np.array([disk((40, 40), 20, 20, 8)] * 4)
    masks[2] = False
    with pytest.raises(ValueError, match="frame 2 has an empty mask"):
        identify(masks)
    with pytest.raises(ValueError, match="signal must be"):
        identify(np.array([disk((40, 40), 20, 20, 8)] * 4), signal="radial")
