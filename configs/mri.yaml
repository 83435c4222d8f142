# MRI/CT slice stacks: intensities of a tissue stay the same from slice to slice, so the region
# means are fixed from the key frame (a whole-frame mean fails: a dark ventricle has the intensity
# of the space outside the head), and a truncated potential ignores pixels that fit neither region
# (vessels, partial volume). On the sample Colin27 slab: mean Dice 0.93 against 0.91 with
# region_stats: fixed and 0.83 with global.
energy:
  kind: region
  potential: truncated
  region_stats: fixed
  stats_band: 6.0
  mu: 0.2
levelset:
  iterations: 40
