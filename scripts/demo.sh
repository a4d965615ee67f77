#!/usr/bin/env bash
# The main command: installs what is missing, builds, generates the embedded default synthetic sequence,
# then starts the three parts of a deployment on loopback as separate processes - hislam_mapper (the neural
# map), hislam_backend (loop detection and Sim(3) PGBA) and hislam_tracker (the public API: sessions and
# tracking; --mapper and --backend point it at the other two) - with a fresh bearer token, and runs the thin client against them: hislam_client streams the
# first HISLAM_DEMO_FRAMES frames (default 90) as JPEG, pulls the trajectory and the mesh. The outputs are
# scored against the sequence's ground truth (`hislam_eval ate`, `hislam_eval mesh` with the trajectory's
# alignment). HISLAM_DEVICE=cuda runs the services on a GPU. scripts/demo_inprocess.sh runs the same job in
# one process (hislam_run).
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
frames=${HISLAM_DEMO_FRAMES:-90}
device=${HISLAM_DEVICE:-cpu}
mkdir -p "$out"
bin="$build_dir/tools"
"$bin/synth/hislam_synth" --config deploy/config/synth_default.yaml --out "$out/sequence" > /dev/null

logs="$out/services"
mkdir -p "$logs"
head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$logs/token"
services=(hislam_mapper hislam_backend hislam_tracker)
cleanup() {
  for name in "${services[@]}"; do
    [ -f "$logs/$name.pid" ] && kill -TERM "$(cat "$logs/$name.pid")" 2>/dev/null || true
  done
  wait 2>/dev/null || true
}
trap cleanup EXIT
# Starts a service on an ephemeral loopback port (its pid in $logs/<name>.pid); waits until it listens.
start() {
  local name=$1; shift
  "$build_dir/services/$name" --listen 127.0.0.1:0 --device "$device" --config deploy/config/demo_cpu.yaml \
    --token-file "$logs/token" "$@" > "$logs/$name.out" 2> "$logs/$name.log" &
  echo $! > "$logs/$name.pid"
  for _ in $(seq 300); do
    grep -q '^listening ' "$logs/$name.out" 2>/dev/null && return
    kill -0 "$(cat "$logs/$name.pid")" 2>/dev/null || break
    sleep 0.1
  done
  echo "$name did not start; see $logs/$name.log" >&2; exit 1
}
port() { awk '/^listening/{print $2}' "$logs/$1.out"; }
start hislam_mapper
start hislam_backend
start hislam_tracker --mapper "127.0.0.1:$(port hislam_mapper)" --backend "127.0.0.1:$(port hislam_backend)"
tracker_port=$(port hislam_tracker)
for _ in $(seq 300); do "$build_dir/clients/hislam_healthcheck" "127.0.0.1:$tracker_port" > /dev/null 2>&1 && break; sleep 0.2; done
echo "--- services ($device), separate processes:"
for name in "${services[@]}"; do echo "    $name pid $(cat "$logs/$name.pid") on 127.0.0.1:$(port "$name")"; done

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
