# hislam_run settings of the README's main command (scripts/demo.sh) on a CPU: the tracker at 320x240
# instead of DROID's 512x384 and a lighter neural map, so the demo finishes in a few minutes on two cores.
# For the paper's settings use tracker_default.yaml and mapper_default.yaml (and --device cuda).
resize_target_area: 76800
window_size: 10
max_factors: 16
iterations: 2
mapper:
  rays_per_iteration: 512
  hash_levels: 12
  log2_table_size: 14
  finest_cell_size_m: 0.06
  voxel_size_m: 0.04
# Loop closure with the demo's window of 10 keyframes: a generated lap at 320x240 has about 17 keyframes.
loop_closure:
  min_index_gap: 12
  min_keyframes: 15
