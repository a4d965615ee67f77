#!/usr/bin/env bash
# The main command: installs what is missing, builds, generates the embedded default synthetic sequence
# and evaluates it. At this stage of the project (the foundation) "evaluate" means checking the generated
# sequence end to end through the same readers and evaluators the SLAM system uses: the sequence is read
# back with the Replica reader, its ground-truth depth maps are fused with its ground-truth poses into a
# point cloud, and that cloud is scored against the ground-truth mesh with `hislam_eval mesh`; the
# trajectory read from traj.txt is scored against groundtruth.txt with `hislam_eval ate`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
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
echo "outputs in $out"
