"""The sparse-field evolution against a set-based NumPy reference, and against the narrow band."""

import numpy as np
import pytest
from scipy import ndimage

from pfseg.levelset import Flow, evolve, kernels, sdf_from_mask

from ..helpers import dice, disk
from . import reference as ref
from .test_evolve import noisy_blob


def _starts():
    shape = (40, 44)
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    checks = ((rr // 5 + cc // 5) % 2 == 0) & (rr > 3) & (rr < 36)  # a long outline: the lists must grow
    return {
        "disk": disk(shape, 20, 22, 11),
        "two": disk(shape, 12, 12, 7) | disk(shape, 26, 30, 9),
        "border": (rr < 15) & (cc > 10),  # cut by the grid's edges
        "checks": checks,
    }


@pytest.mark.parametrize("name", ["disk", "two", "border", "checks"])
def test_layers_match_reference(name):
    phi = sdf_from_mask(_starts()[name])
    work, label, lists, counts = kernels.sparse_layers(phi)
    m, n = phi.shape
    expected_phi, expected_label = ref.sparse_layers(phi)
    got_label = label.reshape(m + 2, n + 2)[1:-1, 1:-1]
    np.testing.assert_array_equal(got_label, expected_label)
    np.testing.assert_allclose(work.reshape(m + 2, n + 2)[1:-1, 1:-1], expected_phi, atol=1e-12)
    for layer in range(-2, 3):
        # the lists hold exactly the labelled points (framed linear indices)
        rows, cols = np.nonzero(expected_label == layer)
        np.testing.assert_array_equal(np.sort(lists[layer + 2, : counts[layer + 2]]), (rows + 1) * (n + 2) + cols + 1)


@pytest.mark.parametrize("name", ["disk", "two", "checks"])
def test_a_steep_level_set_leaves_no_sign_change_without_a_zero_point(name):
    """Twice a distance: neighbours of opposite signs can both lie beyond 0.5; one of them joins the zero layer."""
    phi = 2.0 * sdf_from_mask(_starts()[name])
    work, label, _, _ = kernels.sparse_layers(phi)
    m, n = phi.shape
    got = label.reshape(m + 2, n + 2)[1:-1, 1:-1]
    expected_phi, expected_label = ref.sparse_layers(phi)
    np.testing.assert_array_equal(got, expected_label)
    np.testing.assert_allclose(work.reshape(m + 2, n + 2)[1:-1, 1:-1], expected_phi, atol=1e-12)
    for a, b in ((got[:, :-1], got[:, 1:]), (got[:-1, :], got[1:, :])):
        crossing = np.sign(a) * np.sign(b) < 0
        assert crossing.sum() == 0  # every sign change passes through the zero layer
    assert ((phi[:, :-1] < 0) != (phi[:, 1:] < 0)).any()


def _flow_args(image, phi, hold, edge):
    """Arguments of sparse_steps after phi, and of the dense reference speed after phi and image."""
    g, g_r, g_c = (
        (np.clip(1 - image, 0, 1), np.gradient(image)[0], np.gradient(image)[1]) if edge else (np.zeros((1, 1)),) * 3
    )
    anchor = np.roll(phi, 2, axis=1)
    # a tiny norm saturates the region force: the zero layer jitters, points change layer every step
    c_in, c_out, kind, scale, norm = 0.75, 0.25, kernels.TRUNCATED, 0.2, 0.01
    w_region, w_edge, mu, balloon, aw = 1.0, (0.3 if edge else 0.0), 0.2, 0.1, 0.05
    hold_k = hold.astype(np.uint8) if hold is not None else np.zeros((1, 1), np.uint8)
    kernel = (image, g, g_r, g_c, c_in, c_out, kind, scale, norm, w_region, w_edge, mu, balloon, anchor, aw, hold_k)
    dense = (g, g_r, g_c, c_in, c_out, "truncated", scale, norm, w_region, w_edge, mu, balloon, anchor, aw, hold)
    return kernel, dense


@pytest.mark.parametrize("name", ["disk", "two", "border", "checks"])
@pytest.mark.parametrize("edge", [False, True])
def test_steps_match_reference(name, edge):
    truth = _starts()["two"]
    rng = np.random.default_rng(7)
    image = np.clip(0.25 + 0.5 * truth + rng.normal(0, 0.2, truth.shape), 0, 1)
    phi = sdf_from_mask(_starts()[name])
    hold = np.zeros(truth.shape, bool) if name != "disk" else None
    if hold is not None:
        hold[18:24, :] = True  # an occluder band: only the pull acts there
    kernel, dense = _flow_args(image, phi, hold, edge)
    got = kernels.sparse_steps(phi, *kernel, 0.4, 12)
    expected, _ = ref.sparse_steps(phi, lambda p: ref.speed(p, image, *dense), 12, 0.4)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert not np.array_equal(got < 0, phi < 0)  # it moved


def test_zero_iterations_keep_the_zero_level():
    phi = sdf_from_mask(_starts()["two"])
    kernel, _ = _flow_args(np.zeros(phi.shape), phi, None, False)
    out = kernels.sparse_steps(phi, *kernel, 0.4, 0)
    np.testing.assert_array_equal(out < 0, phi < 0)


@pytest.mark.parametrize("flow", [Flow(), Flow(potential="squared", stats="global"), Flow(stats="band")])
def test_sparse_segments_noisy_blob(flow):
    image, truth = noisy_blob()
    radius = 14 if flow.stats == "band" else 7
    phi = evolve(sdf_from_mask(disk(image.shape, 33, 31, radius)), image, flow, 150, scheme="sparse")
    assert dice(phi < 0, truth) >= 0.95


def test_sparse_edge_flow_with_balloon_segments_disk():
    shape = (60, 60)
    truth = disk(shape, 30, 28, 15)
    image = np.clip(0.2 + 0.6 * truth + np.random.default_rng(4).normal(0, 0.03, shape), 0, 1)
    flow = Flow(w_region=0, w_edge=1, mu=0, balloon=0.5, edge_lambda=0.1)
    phi = evolve(sdf_from_mask(disk(shape, 30, 28, 6)), image, flow, 250, scheme="sparse")
    assert dice(phi < 0, truth) >= 0.95


@pytest.mark.parametrize("name", ["disk", "two", "border"])
def test_sparse_and_narrow_band_agree_within_a_pixel(name):
    truth = _starts()["two"]
    image = np.clip(0.3 + 0.4 * truth + np.random.default_rng(1).normal(0, 0.05, truth.shape), 0, 1)
    start = sdf_from_mask(_starts()[name])
    flow = Flow(stats="fixed", fixed_means=(0.7, 0.3), potential="squared", mu=0.2)
    # a retreating front leaves single-pixel specks behind in both (the trackers drop them so too)
    sparse = evolve(start, image, flow, 30, scheme="sparse", speck_area=4)
    narrow = evolve(start, image, flow, 30, speck_area=4)
    a, b = sparse < 0, narrow < 0
    assert (a ^ b).sum() <= 0.03 * b.sum()
    assert not (a & ~ndimage.binary_dilation(b)).any()
    assert not (b & ~ndimage.binary_dilation(a)).any()
    # a signed distance out to the reach, as the narrow band's
    assert np.abs(sparse).max() == pytest.approx(np.abs(narrow).max())


def test_evolve_refuses_an_unknown_scheme():
    with pytest.raises(ValueError, match="scheme"):
        evolve(sdf_from_mask(disk((20, 20), 10, 10, 5)), np.zeros((20, 20)), Flow(), 5, scheme="dense")
