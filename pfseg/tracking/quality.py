"""Per-frame confidence and the ``suspect`` flag: where a track likely drifted.

Three signs, each scored in [0, 1]; the confidence is the smallest:

- fit: the region energy per unit contour length, relative to the key frame
  of the frame's run (1 = as good a fit as the outlined frame). Score 1 up
  to 1x, 0.5 at 2x, 0 at 3x; suspect above 2x ("low likelihood").
- ESS: the effective sample size as a fraction of the particles. Score 1 from
  10 % up, falling linearly to 0; suspect below 5 % ("collapsed ESS"). A
  one-hypothesis tracker scores 1.
- area: the relative change of area from the frame it was tracked from.
  Score 1 up to 20 %, 0 at 60 %; suspect above 40 % ("sudden area change").

An empty mask has confidence 0 ("region lost").
"""

from __future__ import annotations

import numpy as np


def run_keys(results) -> dict:
    """The key frame each frame's run started from."""
    by_index = {r.index: r for r in results}
    keys = {}
    for r in results:
        k = r
        while k.source is not None:
            k = by_index[k.source]
        keys[r.index] = k.index
    return keys


def assess(results, n_particles: int):
    """Add ``confidence``, ``suspect`` and ``suspect_reasons`` to every result's ``extra``."""
    by_index = {r.index: r for r in results}
    keys = run_keys(results)
    for r in results:
        reasons = []
        if r.is_key:
            r.extra.update(confidence=1.0, suspect=False, suspect_reasons=[])
            continue
        key_fit = max(by_index[keys[r.index]].extra.get("region_per_length", 0.0), 1e-6)
        fit = r.extra.get("region_per_length", 0.0) / key_fit
        fit_score = float(np.clip((3.0 - fit) / 2.0, 0.0, 1.0))
        if fit > 2.0:
            reasons.append("low likelihood")
        ess_frac = r.extra.get("ess", float(n_particles)) / max(n_particles, 1)
        ess_score = float(np.clip(ess_frac / 0.1, 0.0, 1.0)) if n_particles > 1 else 1.0
        if n_particles > 1 and ess_frac < 0.05:
            reasons.append("collapsed ESS")
        src_area = by_index[r.source].area
        change = abs(r.area - src_area) / max(src_area, 1)
        area_score = float(np.clip(1.0 - (change - 0.2) / 0.4, 0.0, 1.0))
        if change > 0.4:
            reasons.append("sudden area change")
        confidence = min(fit_score, ess_score, area_score)
        if r.area == 0:
            confidence = 0.0
            reasons.append("region lost")
        r.extra.update(confidence=round(confidence, 3), fit=round(fit, 3), area_change=round(change, 3),
                       suspect=bool(reasons), suspect_reasons=reasons)
