"""The state model: one object whose sampling and density the filter and the smoother share."""

import numpy as np
import pytest
from scipy import stats

from pfseg.config import load_config
from pfseg.tracking import TRACKERS, run_schedule
from pfseg.tracking.bases import AffineBasis, DeformBasis
from pfseg.tracking.dynamics import GaussMarkovModel, StepDynamics

from ..helpers import moving_disk_sequence


def test_step_density_is_the_exact_gaussian_and_sampling_follows_it():
    step = StepDynamics(np.array([0.7, 0.5, 0.9]), np.array([1.0, 0.3, 2.0]))
    rng = np.random.default_rng(1)
    previous = rng.normal(size=(4, 3))
    following = rng.normal(size=(5, 3))
    L = step.log_density(following, previous)
    want = stats.norm.logpdf(following[None], step.a * previous[:, None], step.std).sum(axis=2)
    np.testing.assert_allclose(L, want, rtol=1e-12)
    # a sample is a v + std * (the generator's next standard normals), in that order
    v = step.sample(previous, np.random.default_rng(3))
    np.testing.assert_array_equal(v, step.a * previous + np.random.default_rng(3).normal(size=(4, 3)) * step.std)


@pytest.mark.parametrize("basis", [DeformBasis(5, "fourier"), DeformBasis(6, "spline"), AffineBasis()])
def test_model_round_trips_through_plain_values(basis):
    model = GaussMarkovModel(basis, ar_coef=0.6, reach=7.0, mode_tracking=False)
    model.add_run(3, np.arange(1, basis.dim + 1) / 10, 25.0)
    model.record(4, StepDynamics(np.full(basis.dim, 0.8), np.full(basis.dim, 0.2)))
    loaded = GaussMarkovModel.from_dict(model.to_dict())
    assert loaded.to_dict() == model.to_dict() and loaded.translation == basis.translation
    # a recorded step is used as recorded; any other step of the run is the run's own dynamics
    np.testing.assert_array_equal(loaded.step(4, 3).std, np.full(basis.dim, 0.2))
    np.testing.assert_array_equal(loaded.step(5, 3).a, np.full(basis.dim, 0.6))
    np.testing.assert_array_equal(loaded.step(5, 3).std, np.arange(1, basis.dim + 1) / 10)
    assert loaded.log_bound(3) == pytest.approx(stats.norm.logpdf(0, 0, np.full(basis.dim, 0.2)).sum())


def test_from_dict_names_what_is_missing():
    with pytest.raises(ValueError, match="no transition model"):
        GaussMarkovModel.from_dict({})
    with pytest.raises(ValueError, match="unknown basis"):
        GaussMarkovModel.from_dict({"basis": "spline", "keys": {"0": {}}})


def test_the_smoother_reads_the_model_the_filter_used():
    frames, truth = moving_disk_sequence(n_frames=5, shape=(40, 48), noise=0.05)
    tracker = TRACKERS["deform_pfmt"](load_config(overrides=["tracker.n_particles=8"]), np.random.default_rng(0))
    try:
        run_schedule(tracker, frames, {0: truth[0]})
    finally:
        tracker.close()
    loaded = GaussMarkovModel.from_dict(tracker.history.model)
    assert loaded.to_dict() == tracker.dynamics.to_dict()
    assert sorted(loaded.ar) == [1, 2, 3, 4] and loaded.basis.dim == tracker.basis.dim


def test_a_component_without_noise_has_a_finite_density_and_bound():
    """translation_noise 0 is allowed: the density and its bound stay finite (a point mass would be NaN)."""
    step = StepDynamics(np.array([0.8, 0.8, 1.0]), np.array([0.0, 1.0, 1.0]))
    L = step.log_density(np.array([[0.0, 0.5, 0.2], [0.1, 0.5, 0.2]]), np.array([[0.0, 0.0, 0.0]]))
    assert np.isfinite(L).all() and L[0, 0] > L[0, 1]
    model = GaussMarkovModel(DeformBasis(4, "spline"), 0.8, 7.0)
    model.add_run(0, [0.0, 0.0, 1.0, 1.0, 1.0, 1.0], 10.0)
    assert np.isfinite(model.log_bound(0))
