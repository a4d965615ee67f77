#!/usr/bin/env bash
# The single-process variant of the main command (scripts/demo.sh runs the services): installs what is missing, builds, generates the embedded default synthetic sequence,
# checks it through the readers and evaluators (ground-truth depth fused with ground-truth poses vs the
# ground-truth mesh), then runs the SLAM job on it: hislam_run tracks the first HISLAM_DEMO_FRAMES frames
# (default 90) and trains the neural map online (--mesh); the tracked trajectory is scored with
# `hislam_eval ate` and the mesh, brought into the ground-truth frame by the trajectory alignment, with
# `hislam_eval mesh`. HISLAM_DEVICE=cuda runs it on a GPU; deploy/config/demo_cpu.yaml keeps it to a few
# minutes on two CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
# HISLAM_SKIP_SETUP=1 with HISLAM_BUILD_DIR: use a build made elsewhere (the GPU machine's
# scripts/gpu_build.sh, which has no package manager to install from) instead of installing and building.
if [ "${HISLAM_SKIP_SETUP:-0}" != 1 ]; then
  bash scripts/install_deps.sh
  bash scripts/build.sh
fi
build_dir=${HISLAM_BUILD_DIR:-build}
out=${HISLAM_DEMO_OUT:-out/demo}
mkdir -p "$out"
bin="$build_dir/tools"
"$bin/synth/hislam_synth" --config deploy/config/synth_default.yaml --out "$out/sequence"
"$bin/dataset/hislam_dataset" --dataset "$out/sequence" --format replica --out "$out/gt_check"
echo "--- trajectory from traj.txt (Replica reader) vs groundtruth.txt"
"$bin/eval/hislam_eval" ate --gt "$out/sequence/groundtruth.txt" --est "$out/gt_check/trajectory.txt"
echo "--- ground-truth depth fused with ground-truth poses vs ground-truth mesh"
"$bin/eval/hislam_eval" mesh --est "$out/gt_check/depth_cloud.ply" --gt "$out/sequence/mesh.ply"
frames=${HISLAM_DEMO_FRAMES:-90}
device=${HISLAM_DEVICE:-cpu}
echo "--- hislam_run: tracking + online neural map, $frames frames on $device"
"$bin/run/hislam_run" --dataset "$out/sequence" --format replica --out "$out/slam" --device "$device" \
  --config deploy/config/demo_cpu.yaml --max-frames "$frames" --mesh
echo "--- tracked trajectory vs ground truth (Sim(3)-aligned)"
"$bin/eval/hislam_eval" ate --gt "$out/sequence/groundtruth.txt" --est "$out/slam/traj_full.txt"
echo "--- mesh vs ground-truth mesh (aligned; the full room, of which the first frames saw a part)"
"$bin/eval/hislam_eval" mesh --est "$out/slam/mesh.ply" --gt "$out/sequence/mesh.ply" \
  --transform "$out/slam/mesh_gt_from_map.txt"
echo "outputs in $out (SLAM: $out/slam/traj_full.txt, $out/slam/mesh.ply, $out/slam/summary.json)"
