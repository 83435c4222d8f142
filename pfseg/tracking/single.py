"""``single``: one hypothesis, a per-frame level set started from the last result (the usual approach)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..config import Config
from ..levelset import edges_for, energy, evolve, means_and_spread, sdf_from_mask
from .frame_result import FrameResult
from .tracker import Tracker, flow_from_config


def key_stats(image, mask, band):
    """Means and noise of a key frame: inside the region, and outside within ``band`` pixels of it."""
    phi = sdf_from_mask(mask)
    outside = (phi > 0) & (phi < band)
    if not outside.any():
        outside = ~np.asarray(mask, bool)
    return means_and_spread(image, np.asarray(mask, bool), outside)


def fixed_flow(flow, image, mask, band):
    """The flow with region statistics fixed from a key frame."""
    c_in, c_out, spread = key_stats(image, mask, band)
    return replace(flow, fixed_means=(c_in, c_out), fixed_spread=spread)


class SingleTracker(Tracker):
    """Evolve the previous frame's level set on the current frame for ``levelset.iterations`` steps."""

    name = "single"

    def __init__(self, config: Config, rng: np.random.Generator):
        super().__init__(config, rng)  # rng unused: the single tracker draws nothing
        # placeholder means: start() fixes them from each key frame
        self.flow = flow_from_config(config, fixed_means=(0.0, 1.0))

    def _edges(self, image):
        return edges_for(image, self.flow)

    def _result(self, index, image, phi, flow, is_key, edges):
        e = energy(image, phi, flow, edges=edges)
        mask = phi < 0
        return FrameResult(
            index=index,
            mask=mask,
            energy=e["total"],
            is_key=is_key,
            extra={
                "ess": 1.0,
                "modes": 1,
                "c_in": e["c_in"],
                "c_out": e["c_out"],
                "length": e["length"],
                "region_per_length": e["region"] / max(e["length"], 1.0),
            },
            probability=(mask * 255).astype(np.uint8),
        )

    def start(self, index, image, mask):
        flow = self.flow
        if flow.stats == "fixed":
            flow = fixed_flow(flow, image, mask, self.config.energy.stats_band)
        phi = sdf_from_mask(mask)
        result = self._result(index, image, phi, flow, True, self._edges(image))
        result.mask = np.asarray(mask, dtype=bool).copy()
        result.probability = (result.mask * 255).astype(np.uint8)
        return (phi, flow), result

    def step(self, index, image, state):
        prev_phi, flow = state
        ls = self.config.levelset
        edges = self._edges(image)
        phi = evolve(
            prev_phi,
            image,
            flow,
            ls.iterations,
            band_width=ls.band_width,
            dt=ls.dt,
            reinit_every=ls.reinit_every,
            edges=edges,
            scheme=ls.scheme,
        )
        return (phi, flow), self._result(index, image, phi, flow, False, edges)
