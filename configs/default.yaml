# pfseg defaults: every key with its default value (`pfseg config show --schema` explains each).
# Copy this file and change what you need; keys you leave out keep these values.
input:
  axis: z                 # volume axis to slice along: x | y | z
  window: null            # [lo, hi] fixed intensity window (CT); null = robust percentiles
  percentiles: [1.0, 99.0]
  series: null            # DICOM SeriesInstanceUID when a folder holds several
  nan: refuse            # refuse | fill (NaN/Inf voxels filled with their frame's median)
energy:
  kind: region            # region | edge | mixed
  potential: truncated    # squared | lorentzian | leclerc | truncated
  potential_scale: 0.35   # sigma/tau as a fraction of the contrast |c_in - c_out|
  region_stats: fixed     # fixed (from the key frame) | band | window | global
  stats_band: 6.0
  mu: 0.2                 # length weight
  edge_weight: 0.5        # share of the edge term when kind is mixed
  edge_sigma: 1.5
  edge_lambda: 0.05
  balloon: 0.0
  presmooth: 1.0          # Gaussian std (px) of the frames the particles see (at most 1/3 of the key's inscribed radius)
  occlusion: neutral      # neutral (pixels beyond all the key frame showed count as neither inside nor outside) | none
  evidence: measured      # measured (image energy weighted by the key frame's smoothed CNR) | full
  illumination: none      # none (region intensities as at the key frame) | field (a smooth field per region, refitted each frame)
  illumination_degree: 2  # field: degree of the Legendre polynomials (0: gain and offset)
  illumination_prior: 200.0  # field: pull towards the last frame's fields, pixels per coefficient
levelset:
  iterations: 40
  band_width: 4.0
  dt: 0.4
  reinit_every: 5
tracker:
  method: deform_pfmt     # deform_pfmt | affine_pfmt | condensation | single
  n_particles: 64
  K: 8                    # deform_pfmt basis points; auto (pfseg run only): first pass, sysid, second pass
  interpolation: spline   # spline | fourier
  ar_coef: 0.7            # A = ar_coef * I in v_t = A v_(t-1) + n_t
  motion: measured        # measured (the translation's A from the track, shrunk towards ar_coef) | fixed
  translation_noise: 1.0  # pixels per frame
  deform_noise: 0.03      # fraction of the object's equivalent radius
  affine_noise: 0.03      # affine_pfmt / condensation: linear part per frame
  mt_iterations: 20       # mode-tracking level-set steps
  residual_var: 16.0      # Delta_r of mode tracking: larger = freer to follow the data
  obs_scale: 0.5          # sigma_obs^2 / key contour length
  shape_weight: 0.6       # shape memory: key shape at the particle's pose (0 = off)
  ess_threshold: 0.5
  resampling: systematic  # systematic | stratified | residual | multinomial
  estimate: mean          # mean | map
  workers: 0              # 0 = all cores
  proposal: stp           # stp | css (covariance scaled sampling)
  css_scale: 8.0          # css: covariance inflation s
  css_max_modes: 4        # css: modes kept in the posterior mixture
  css_max_spread: 5.0     # css: largest proposal std after inflation / the dynamics' noise std
init:
  auto_iterations: 200
  min_area: 4
output:
  overview_frames: 12
  contour_points: 0       # 0 = one contour point per pixel of perimeter
  probability: false      # write probability/NNNN.png
smoother:
  method: ffbsi           # ffbsi | rejection | mcmc (backward simulation)
  trajectories: 100       # R, smoothed trajectories per run
  moves: 0                # sweeps of Metropolis-Hastings moves after backward simulation (0 = none)
  seed: 0
pipeline:                 # pfseg run
  init: null              # --init spec (pfseg run --init overrides it)
  smooth: true
  sysid: true
  sysid_source: smooth    # smooth | track: the masks sysid measures
  residual: 0.05          # sysid: share of power left above f_min
  first_pass_K: 8         # K of the first pass when tracker.K is auto
