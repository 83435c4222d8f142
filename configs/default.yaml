# pfseg defaults: every key with its default value (`pfseg config show --schema` explains each).
# Copy this file and change what you need; keys you leave out keep these values.
input:
  axis: z                 # volume axis to slice along: x | y | z
  window: null            # [lo, hi] fixed intensity window (CT); null = robust percentiles
  percentiles: [1.0, 99.0]
  series: null            # DICOM SeriesInstanceUID when a folder holds several
energy:
  kind: region            # region | edge | mixed
  potential: truncated    # squared | lorentzian | leclerc | truncated
  potential_scale: 0.5    # sigma/tau as a fraction of the contrast |c_in - c_out|
  region_stats: band      # band | window | fixed | global
  stats_band: 6.0
  mu: 0.2                 # length weight
  edge_weight: 0.5        # share of the edge term when kind is mixed
  edge_sigma: 1.5
  edge_lambda: 0.05
  balloon: 0.0
levelset:
  iterations: 40
  band_width: 4.0
  dt: 0.4
  reinit_every: 5
tracker:
  method: single
init:
  auto_iterations: 200
  min_area: 4
output:
  overview_frames: 12
  contour_points: 0       # 0 = one contour point per pixel of perimeter
