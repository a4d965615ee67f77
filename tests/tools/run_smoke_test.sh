#!/usr/bin/env bash
# usage: run_smoke_test.sh HISLAM_SYNTH HISLAM_RUN HISLAM_EVAL WORK_DIR HISLAM_PRIORS
# hislam_run end to end on a short generated sequence: every input frame gets a pose, the keyframe outputs and
# summary are written, bad flags are refused. (Tracking accuracy is asserted by FrontendTest.)
set -euo pipefail
synth=$1 run=$2 eval=$3 work=$4 priors=$5
rm -rf "$work" && mkdir -p "$work"
"$synth" --out "$work/seq" --frames 300 --width 256 --height 192 --seed 7 > /dev/null
cat > "$work/fast.yaml" <<'YAML'
resize_target_area: 49152
flow_threshold: 1.5
warmup_keyframes: 4
init_iterations: 2
iterations: 1
window_size: 6
max_factors: 8
forward_backward: false
YAML
"$run" --dataset "$work/seq" --format replica --out "$work/out" --config "$work/fast.yaml" --max-frames 24 \
  > "$work/run.log"
grep -q '^run_frames 24 keyframes ' "$work/run.log"
[ "$(grep -vc '^#' "$work/out/traj_full.txt")" -eq 24 ]
[ -s "$work/out/traj_kf.txt" ] && [ -s "$work/out/summary.json" ]
ls "$work/out/depth/"kf*.png > /dev/null
grep -q '"frames": 24' "$work/out/summary.json"
"$eval" ate --gt "$work/seq/groundtruth.txt" --est "$work/out/traj_full.txt" | grep -q '^matched 24$'
# Every shipped hislam_run configuration loads: its keys parse and validate (each followed by fast.yaml, to
# stay quick).
config_dir="$(cd "$(dirname "$0")/../../deploy/config" && pwd)"
for config in "$config_dir"/tracker_*.yaml "$config_dir"/mapper_default.yaml "$config_dir"/demo_cpu.yaml; do
  "$run" --dataset "$work/seq" --format replica --out "$work/config_check" --config "$config" \
    --config "$work/fast.yaml" --max-frames 3 > /dev/null || { echo "config $config fails to load"; exit 1; }
done
# Unknown configuration keys and devices are errors, not silent defaults.
echo "flow_treshold: 2.0" > "$work/typo.yaml"
if "$run" --dataset "$work/seq" --out "$work/x" --config "$work/typo.yaml" 2> "$work/typo.log"; then exit 1; fi
grep -q "unknown key 'flow_treshold'" "$work/typo.log"
if "$run" --dataset "$work/seq" --out "$work/x" --device tpu 2> /dev/null; then exit 1; fi
# Mapping on ground truth (no tracker) and on the tracker's keyframes: mesh, transform and map figures.
cat > "$work/map.yaml" <<'YAML'
mapper:
  rays_per_iteration: 256
  hash_levels: 8
  log2_table_size: 12
  finest_cell_size_m: 0.08
  voxel_size_m: 0.08
YAML
"$run" --dataset "$work/seq" --format replica --out "$work/gtmap" --config "$work/fast.yaml" \
  --config "$work/map.yaml" --max-frames 12 --mesh --poses gt --depth gt > "$work/gtmap.log"
grep -q '^map_keyframes ' "$work/gtmap.log"
[ -s "$work/gtmap/mesh.ply" ] && grep -q '"rendered_depth_l1_m": 0\.' "$work/gtmap/summary.json"
"$eval" mesh --est "$work/gtmap/mesh.ply" --gt "$work/seq/mesh.ply" --samples 5000 | grep -q '^acc_cm '
"$run" --dataset "$work/seq" --format replica --out "$work/map" --config "$work/fast.yaml" \
  --config "$work/map.yaml" --max-frames 24 --mesh --no-refine > "$work/map.log"
[ -s "$work/map/mesh.ply" ] && [ -s "$work/map/mesh_gt_from_map.txt" ]
grep -q '"map_iterations": ' "$work/map/summary.json"
echo "mapper: {rays_per_iteration: 0}" > "$work/badmap.yaml"
if "$run" --dataset "$work/seq" --out "$work/x" --config "$work/badmap.yaml" 2> /dev/null; then exit 1; fi
echo "mapper: {consistency_radius: 0}" > "$work/badcheck.yaml"
if "$run" --dataset "$work/seq" --out "$work/x" --config "$work/badcheck.yaml" 2> "$work/badcheck.log"; then exit 1; fi
grep -q "neighbour_radius" "$work/badcheck.log"
if "$run" --dataset "$work/seq" --out "$work/x" --poses gt 2> /dev/null; then exit 1; fi
# Monocular priors made from the ground truth: the JDSA runs, the prior normals reach the map, and
# summary.json has the depth rows (aligned prior, BA only from the ablation frontend, BA + JDSA, rendered).
"$priors" make --dataset "$work/seq" --out "$work/priors" --seed 2 > "$work/priors.log"
grep -q '^frames 300' "$work/priors.log"
[ -s "$work/priors/depth/frame000000.png" ] && [ -s "$work/priors/normal/frame000000.png" ]
"$run" --dataset "$work/seq" --format replica --out "$work/jdsa" --config "$work/fast.yaml" \
  --config "$work/map.yaml" --max-frames 24 --mesh --no-refine --priors "$work/priors" > "$work/jdsa.log"
grep -q '^depth_l1_aligned_prior_m 0\.[0-9]* depth_l1_ba_only_m [0-9.]* depth_l1_ba_jdsa_m [0-9.]*$' "$work/jdsa.log"
grep -q '"jdsa": true' "$work/jdsa/summary.json"
grep -Eq '"keyframes_with_normal_prior": [1-9]' "$work/jdsa/summary.json"
grep -Eq '"jdsa_calls": [1-9]' "$work/jdsa/summary.json"
grep -q '"prior_failures": 0' "$work/jdsa/summary.json"
grep -Eq '"rendered_depth_l1_m": [0-9]' "$work/jdsa/summary.json"
if "$run" --dataset "$work/seq" --out "$work/x" --priors "$work/missing" 2> "$work/nopriors.log"; then exit 1; fi
grep -q "not a folder" "$work/nopriors.log"
echo "hislam_run smoke ok"
