#!/usr/bin/env bash
# The issue-8 measurements on the GPU machine, in one command (with .gpu-bundle/ carried over as for
# scripts/gpu_build.sh, see README "Building on the NVIDIA GPU machine"):
#     bash scripts/gpu_bench.sh [--build-dir build-gpu] [--frames 300]
# Builds only what it runs, then prints the CUDA test summary and the `key value` lines of
# hislam_bench_pipeline with the default kernels (matcher, reprojection, BA, hash grid) and with none (the
# tensor code; one lap, same machine, so the rows compare), with four CUDA lanes per matched point, the
# tracker alone (--mapping off) and on the thread's stream (--tracker-stream current), the two-lap run with
# loop closure and mesh metrics (again with the loop closure on the tracker's stream, --loop-stream
# tracker), the first 60 frames (the CPU ratio's command), an 80-frame profile, and the field (kernels
# pipelined and per phase, tensor hash grid), PGBA and per-call tracker (features, match, BA) benchmarks. Logs go to $OUT (the device tool's folder) or ./gpu-bench-logs,
# packed into gpu-bench.tgz there (the device tool fetches only a few files).
set -uo pipefail
cd "$(dirname "$0")/.."
build_dir=build-gpu
frames=300
while [ $# -gt 0 ]; do
  case "$1" in
    --build-dir) build_dir=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -f .gpu-bundle/debian-dev.tgz ]; then
  tar xzf .gpu-bundle/debian-dev.tgz -C /
elif [ ! -f /usr/lib/x86_64-linux-gnu/cmake/absl/abslConfig.cmake ]; then
  echo "no .gpu-bundle/debian-dev.tgz and no Debian development files (see scripts/gpu_build.sh)" >&2
  exit 1
fi
logs=${OUT:-gpu-bench-logs}
mkdir -p "$logs"
torch_prefix=$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$torch_prefix" \
  -DCMAKE_CUDA_COMPILER="$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)" \
  -DHISLAM_WITH_CUDA=ON -DHISLAM_WITH_OPENCV=OFF > "$logs/build.log" 2>&1 || { tail -30 "$logs/build.log"; exit 1; }
cmake --build "$build_dir" --parallel "$(nproc)" --target hislam_bench_pipeline hislam_bench_field \
  hislam_bench_pgba hislam_bench_tracker tracking_test mapping_test geometry_test core_test pipeline_test >> "$logs/build.log" 2>&1 ||
  { grep -E "error" -A3 "$logs/build.log" | head -40; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-4}
for t in tracking/tracking_test mapping/mapping_test geometry/geometry_test core/core_test pipeline/pipeline_test; do
  "$build_dir/tests/$t" --gtest_filter='*Cuda*:*CUDA*:*Kernel*:*Fused*:*HighPriority*' --gtest_brief=1 \
    > "$logs/$(basename $t).txt" 2>&1
  echo "$t rc=$? $(grep -E '^\[  (PASSED|FAILED)' "$logs/$(basename $t).txt" | tr '\n' ' ')"
done
bench="$build_dir/tools/bench/hislam_bench_pipeline"
config=deploy/config/tracker_default.yaml
printf 'matcher_cuda_kernels: false\nba_cuda_kernels: false\nframe_distance_cuda_kernel: false\nmapper:\n  hash_grid_cuda_kernels: false\n  field_cuda_kernels: false\n  rendering_cuda_kernels: false\n' \
  > "$logs/no_kernels.yaml"
keys='fps|stage_ms|mapping_ms|mapping_sync|ate|mesh|gpu_|cuda_alloc|keyframes|frame_ms|loops|pgba'
run() {
  local name=$1; shift
  timeout 240 "$bench" --device cuda "$@" > "$logs/$name.txt" 2>&1
  echo "--- $name (rc=$?): $*"
  grep -E "$keys" "$logs/$name.txt" | tr '\n' ' '
  echo
}
run all_kernels --frames "$frames" --frame-log "$logs/all_kernels_frames.txt"
run no_kernels --frames "$frames" --config "$config" --config "$logs/no_kernels.yaml"
# Settings added without device time, off by default until these rows show them better (same machine).
printf 'matcher_cuda_lanes_per_point: 4\n' > "$logs/matcher_lanes4.yaml"
run matcher_lanes4 --frames "$frames" --config "$config" --config "$logs/matcher_lanes4.yaml"
run tracker_alone --frames "$frames" --mapping off
run tracker_current_stream --frames "$frames" --tracker-stream current
run two_laps --mesh-metrics --frame-log "$logs/two_laps_frames.txt"
run two_laps_loop_on_tracker_stream --mesh-metrics --loop-stream tracker
run frames60 --frames 60
# The tracker thread's operator profile over 80 frames (kernels by device time, operators by host time,
# waits per scope), for what to fix next; a profiled run is slower, so only its tables count.
run profile --frames 200 --profile-frames 80 --profile-start 100
# The mapping goal's figure first (no synchronisation inside the timed loop, as the mapper runs), then a
# synchronisation per phase (per-phase times), then the tensor hash grid.
for flags in "--iterations 100 --warmup 10 --pipelined" "" --tensor-hash-grid; do
  echo "--- hislam_bench_field --device cuda $flags"
  timeout 60 "$build_dir/tools/bench/hislam_bench_field" --device cuda $flags | grep -E "kernels|_ms" | tr '\n' ' '
  echo
done
timeout 120 "$build_dir/tools/bench/hislam_bench_pgba" --device cuda | grep -E "_ms " | tr '\n' ' '
echo
# Per-call features, match and BA times (one window BA, one pose-only BA), the tracker's building blocks.
echo "--- hislam_bench_tracker --device cuda --skip-frontend --repeats 20"
timeout 120 "$build_dir/tools/bench/hislam_bench_tracker" --device cuda --skip-frontend --repeats 20 \
  > "$logs/bench_tracker.txt" 2>&1
grep -E "_ms|_error_m" "$logs/bench_tracker.txt" | tr '\n' ' '
echo
(cd "$logs" && tar czf gpu-bench.tgz --exclude gpu-bench.tgz ./*.txt ./*.yaml ./*.log 2>/dev/null)
