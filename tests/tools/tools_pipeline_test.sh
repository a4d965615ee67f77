#!/usr/bin/env bash
# usage: tools_pipeline_test.sh HISLAM_SYNTH HISLAM_DATASET HISLAM_EVAL WORK_DIR
# Fails (non-zero) when a tool fails or a metric is outside its bound.
set -euo pipefail
synth=$1 dataset=$2 eval=$3 work=$4
rm -rf "$work" && mkdir -p "$work"

"$synth" --out "$work/seq" --frames 40 --width 320 --height 240 --seed 7 > "$work/synth.log"
tail -n 1 "$work/synth.log" | grep -q '^synth_frames 40 '
for f in traj.txt groundtruth.txt calib.txt mesh.ply scene.yaml results/frame000039.jpg results/depth000039.png; do
  [ -f "$work/seq/$f" ] || { echo "missing $f"; exit 1; }
done

"$dataset" --dataset "$work/seq" --out "$work/check" --frame-stride 5 > "$work/dataset.log"
grep -q '^dataset_frames 40 with_depth 40 with_pose 40 ' "$work/dataset.log"

# traj.txt (camera-to-world matrices) and groundtruth.txt (TUM) must describe the same trajectory.
"$eval" ate --gt "$work/seq/groundtruth.txt" --est "$work/check/trajectory.txt" > "$work/ate.log"
awk '/^ate_rmse_m/ { exit !($2 < 1e-6) }' "$work/ate.log"
awk '/^matched/ { exit !($2 == 40) }' "$work/ate.log"

# Ground-truth depth fused with ground-truth poses lies on the ground-truth mesh: the accuracy is the
# sampling noise of the protocol (about 1 cm for a room with 200k samples); every point is within 5 cm.
"$eval" mesh --est "$work/check/depth_cloud.ply" --gt "$work/seq/mesh.ply" > "$work/mesh.log"
cat "$work/mesh.log"
awk '/^acc_cm/ { exit !($2 < 2.0 && $8 > 99.9) }' "$work/mesh.log"

# A corrupted trajectory is reported with file and line and a non-zero exit.
sed '3s/.*/1.0 nan 0 0 0 0 0 1/' "$work/seq/groundtruth.txt" > "$work/bad.txt"
if "$eval" ate --gt "$work/bad.txt" --est "$work/check/trajectory.txt" 2> "$work/bad.log"; then
  echo "corrupt trajectory accepted"; exit 1
fi
grep -q 'bad.txt:3' "$work/bad.log"
echo "tools pipeline ok"
