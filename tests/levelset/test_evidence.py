import numpy as np

from pfseg.levelset.energy import FULL_EVIDENCE_CNR, evidence, evidence_weight

from ..helpers import disk


def test_white_noise_averages_away_texture_does_not():
    rng = np.random.default_rng(0)
    shape = (80, 80)
    obj = disk(shape, 40, 40, 15)
    # per-pixel contrast-to-noise 0.7 in white noise: the smoothed ratio is several times that
    noisy = 0.5 + 0.07 * obj + rng.normal(0, 0.1, shape)
    assert evidence(noisy, obj) > FULL_EVIDENCE_CNR and evidence_weight(evidence(noisy, obj)) == 1.0
    # the same mean inside and outside, the outside made of darker and brighter tissue in sectors
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    patches = np.where(np.sin(4 * np.arctan2(rr - 40, cc - 40)) > 0, 0.35, 0.65)
    tissue = np.where(obj, 0.5, patches) + rng.normal(0, 0.02, shape)
    assert evidence(tissue, obj) < 0.5 and evidence_weight(evidence(tissue, obj)) < 0.03


def test_evidence_weight_is_the_squared_ratio_below_full():
    assert evidence_weight(FULL_EVIDENCE_CNR / 2) == 0.25
    assert evidence_weight(0.0) == 0.0 and evidence_weight(float("inf")) == 1.0
    # a noise-free image: a very large ratio, no division by zero
    shape = (40, 40)
    obj = disk(shape, 20, 20, 8)
    assert evidence(obj.astype(float), obj) > 100 and evidence_weight(evidence(obj.astype(float), obj)) == 1.0
