# pfseg run INPUT -c configs/pipeline.yaml --init SPEC -o OUT
# track -> smooth -> sysid; with tracker.K: auto the track's K comes from a first pass measured by sysid.
tracker:
  method: deform_pfmt
  K: auto
smoother:
  method: ffbsi
  trajectories: 100
  moves: 0
pipeline:
  smooth: true
  sysid: true
  sysid_source: smooth
  residual: 0.05
  first_pass_K: 8
