"""``single``: one hypothesis, a per-frame level set started from the last result (the usual approach)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..config import Config
from ..levelset import edge_map, energy, evolve, sdf_from_mask
from .base import FrameResult, flow_from_config


def key_means(image, mask, band):
    """Inside/outside medians of a key frame, outside taken within ``band`` pixels of the region."""
    phi = sdf_from_mask(mask)
    outside = (phi > 0) & (phi < band)
    c_in = float(np.median(image[mask]))
    c_out = float(np.median(image[outside])) if outside.any() else float(np.median(image[~mask]))
    return c_in, c_out


class SingleTracker:
    """Evolve the previous frame's level set on the current frame for ``levelset.iterations`` steps."""

    name = "single"

    def __init__(self, config: Config, rng: np.random.Generator):
        self.config = config
        self.rng = rng  # unused: the single tracker draws nothing, kept for the common interface
        self.flow = flow_from_config(config, fixed_means=(0.0, 1.0))

    def _edges(self, image):
        f = self.flow
        return edge_map(image, f.edge_sigma, f.edge_lambda) if f.w_edge > 0 else None

    def _result(self, index, image, phi, flow, is_key, edges):
        e = energy(image, phi, flow, edges=edges)
        return FrameResult(index=index, mask=phi < 0, energy=e["total"], is_key=is_key, source=None, seconds=0.0,
                           extra={"c_in": e["c_in"], "c_out": e["c_out"], "length": e["length"]})

    def start(self, index, image, mask):
        flow = self.flow
        if flow.stats == "fixed":
            flow = replace(flow, fixed_means=key_means(image, mask, self.config.energy.stats_band))
        phi = sdf_from_mask(mask)
        result = self._result(index, image, phi, flow, True, self._edges(image))
        result.mask = np.asarray(mask, dtype=bool).copy()
        return (phi, flow), result

    def step(self, index, image, state):
        prev_phi, flow = state
        ls = self.config.levelset
        edges = self._edges(image)
        phi = evolve(prev_phi, image, flow, ls.iterations, band_width=ls.band_width, dt=ls.dt,
                     reinit_every=ls.reinit_every, edges=edges)
        return (phi, flow), self._result(index, image, phi, flow, False, edges)
