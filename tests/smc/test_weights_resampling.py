import numpy as np
import pytest
from scipy import stats

from pfseg.smc import RESAMPLING, FrameParticles, ParticleHistory, Weights, pack_polygons, resample_if_needed

SCHEMES = list(RESAMPLING)


def test_weights_normalise_with_log_sum_exp():
    w = Weights(np.array([1000.0, 1000.0 + np.log(3.0)]))  # would overflow without log-sum-exp
    np.testing.assert_allclose(w.W, [0.25, 0.75])
    assert w.ESS == pytest.approx(1 / (0.25**2 + 0.75**2))
    assert Weights.uniform(8).ESS == pytest.approx(8)


def test_weights_are_immutable_and_add():
    w = Weights(np.zeros(3))
    with pytest.raises(ValueError):
        w.lw[0] = 1.0
    w2 = w.add([0.0, np.log(2), -np.inf])
    np.testing.assert_allclose(w2.W, [1 / 3, 2 / 3, 0])
    np.testing.assert_allclose(w.W, 1 / 3)
    assert w2.normalised().log_norm == pytest.approx(0.0)


@pytest.mark.parametrize("bad", [np.array([]), np.array([np.nan, 0]), np.array([-np.inf, -np.inf])])
def test_weights_validate(bad):
    with pytest.raises(ValueError):
        Weights(bad)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_scheme_is_unbiased(scheme):
    """Mean number of copies over many draws equals M * W, within Monte Carlo error."""
    rng = np.random.default_rng(0)
    W = np.array([0.5, 0.2, 0.15, 0.1, 0.04, 0.01])
    M, reps = 10, 4000
    counts = np.zeros((reps, len(W)))
    for r in range(reps):
        counts[r] = np.bincount(RESAMPLING[scheme](W, M, rng), minlength=len(W))
    mean = counts.mean(axis=0)
    se = counts.std(axis=0, ddof=1) / np.sqrt(reps) + 1e-9
    assert np.all(np.abs(mean - M * W) <= 4 * se + 1e-6), (mean, M * W)
    assert (counts.sum(axis=1) == M).all()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_scheme_reproducible_with_fixed_generator(scheme):
    W = np.random.default_rng(1).dirichlet(np.ones(20))
    a = RESAMPLING[scheme](W, 20, np.random.default_rng(42))
    b = RESAMPLING[scheme](W, 20, np.random.default_rng(42))
    assert np.array_equal(a, b) and a.dtype.kind == "i" and a.min() >= 0 and a.max() < 20


@pytest.mark.parametrize("scheme", ["systematic", "stratified", "residual"])
def test_low_variance_schemes_beat_multinomial(scheme):
    rng = np.random.default_rng(3)
    W = rng.dirichlet(np.ones(30))

    def var(s):
        return np.var([np.bincount(RESAMPLING[s](W, 30, rng), minlength=30) for _ in range(2000)], axis=0).sum()

    assert var(scheme) < var("multinomial")


def test_multinomial_counts_follow_multinomial_law():
    rng = np.random.default_rng(5)
    W = np.array([0.6, 0.3, 0.1])
    counts = np.array([np.bincount(RESAMPLING["multinomial"](W, 1, rng), minlength=3) for _ in range(3000)]).sum(0)
    assert stats.chisquare(counts, 3000 * W).pvalue > 0.001


def test_resample_if_needed_triggers_on_ess():
    rng = np.random.default_rng(0)
    even = Weights(np.zeros(10))
    anc, w, done = resample_if_needed(even, 0.5, "systematic", rng)
    assert not done and np.array_equal(anc, np.arange(10))
    skew = Weights(np.r_[10.0, np.zeros(9)])
    anc, w, done = resample_if_needed(skew, 0.5, "systematic", rng)
    assert done and (anc == 0).sum() >= 9 and w.ESS == pytest.approx(10)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_schemes_validate(scheme):
    with pytest.raises(ValueError, match="sum to 1"):
        RESAMPLING[scheme](np.array([0.5, 0.2]), 3, np.random.default_rng(0))


def test_history_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    history = ParticleHistory()
    for t, source in ((0, None), (1, 0)):
        polys = [[rng.normal(size=(5, 2)), rng.normal(size=(3, 2))], [rng.normal(size=(4, 2))]]
        pts, off, parts = pack_polygons(polys)
        history.add(
            FrameParticles(
                t,
                source,
                pts,
                off,
                parts,
                rng.normal(size=(2, 4)),
                np.log([0.3, 0.7]),
                np.array([-1, -1]) if source is None else np.array([1, 1]),
            )
        )
    history.save(tmp_path / "p.npz")
    back = ParticleHistory.load(tmp_path / "p.npz")
    assert sorted(back.frames) == [0, 1] and back.frames[0].source is None and back.frames[1].source == 0
    np.testing.assert_allclose(back.frames[1].states, history.frames[1].states)
    assert [len(p) for p in back.frames[1].polygons(0)] == [5, 3]
    np.testing.assert_allclose(back.frames[1].polygons(1)[0], history.frames[1].polygons(1)[0], atol=1e-6)
