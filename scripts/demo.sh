#!/usr/bin/env bash
# The main command: installs what is missing, builds, generates the embedded default synthetic sequence,
# then starts the three parts of a deployment on loopback as separate processes - hislam_mapper (the neural
# map) and hislam_tracker (sessions, tracking and the loop-closure backend; --mapper points it at the
# mapper) - with a fresh bearer token, and runs the thin client against them: hislam_client streams the
# first HISLAM_DEMO_FRAMES frames (default 90) as JPEG, pulls the trajectory and the mesh. The outputs are
# scored against the sequence's ground truth (`hislam_eval ate`, `hislam_eval mesh` with the trajectory's
# alignment). HISLAM_DEVICE=cuda runs the services on a GPU. scripts/demo_inprocess.sh runs the same job in
# one process (hislam_run).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
build_dir=${HISLAM_BUILD_DIR:-build}
out=${HISLAM_DEMO_OUT:-out/demo}
frames=${HISLAM_DEMO_FRAMES:-90}
device=${HISLAM_DEVICE:-cpu}
mkdir -p "$out"
bin="$build_dir/tools"
"$bin/synth/hislam_synth" --config deploy/config/synth_default.yaml --out "$out/sequence" > /dev/null

logs="$out/services"
mkdir -p "$logs"
head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$logs/token"
pids=()
cleanup() { for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
# Starts a service on an ephemeral loopback port and echoes the port once it listens.
start() {
  local name=$1; shift
  "$build_dir/services/$name" --listen 127.0.0.1:0 --device "$device" --config deploy/config/demo_cpu.yaml \
    --token-file "$logs/token" "$@" > "$logs/$name.out" 2> "$logs/$name.log" &
  pids+=($!)
  for _ in $(seq 300); do
    if grep -q '^listening ' "$logs/$name.out" 2>/dev/null; then awk '/^listening/{print $2}' "$logs/$name.out"; return; fi
    kill -0 "${pids[-1]}" 2>/dev/null || break
    sleep 0.1
  done
  echo "$name did not start; see $logs/$name.log" >&2; exit 1
}
mapper_port=$(start hislam_mapper)
tracker_port=$(start hislam_tracker --mapper "127.0.0.1:$mapper_port")
for _ in $(seq 300); do "$build_dir/clients/hislam_healthcheck" "127.0.0.1:$tracker_port" > /dev/null 2>&1 && break; sleep 0.2; done
echo "--- services: hislam_mapper pid ${pids[0]} on 127.0.0.1:$mapper_port, hislam_tracker pid ${pids[1]} on 127.0.0.1:$tracker_port ($device)"

echo "--- hislam_client: streaming $frames frames"
"$build_dir/clients/hislam_client" --server "127.0.0.1:$tracker_port" --token-file "$logs/token" run \
  --dataset "$out/sequence" --format replica --max-frames "$frames" --out "$out/client"
cleanup
trap - EXIT

echo "--- trajectory from the services vs ground truth (Sim(3)-aligned)"
"$bin/eval/hislam_eval" ate --gt "$out/sequence/groundtruth.txt" --est "$out/client/traj_full.txt" \
  --write-alignment "$out/client/gt_from_trajectory.txt"
echo "--- mesh from the services vs ground-truth mesh (by the trajectory's alignment; the full room, of which"
echo "    the first frames saw a part)"
"$bin/eval/hislam_eval" mesh --est "$out/client/mesh.ply" --gt "$out/sequence/mesh.ply" \
  --transform "$out/client/gt_from_trajectory.txt"
echo "outputs in $out/client (traj_full.txt, traj_kf.txt, mesh.ply, client_summary.json); service logs in $logs"
