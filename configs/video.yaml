# Video frames: edges carry more of the signal than in MRI and illumination drifts, so mix the
# edge energy in and take region statistics from a window around the object.
input:
  percentiles: [0.5, 99.5]
energy:
  kind: mixed
  edge_weight: 0.3
  potential: lorentzian
  region_stats: window
  stats_band: 8.0
  mu: 0.15
levelset:
  iterations: 30
