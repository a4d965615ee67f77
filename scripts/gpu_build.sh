#!/usr/bin/env bash
# Builds the project against the CUDA libtorch of the GPU machine (NVIDIA H100/H200, torch 2.11 + CUDA 13
# inside Python's torch package) and runs the unit tests there. The machine lacks the Debian development
# files, so first pack them on a Debian 12 development machine:
#     ../shared/tools/gpu-bundle.sh .gpu-bundle
# and carry .gpu-bundle/ to the GPU machine. Then, on the GPU machine, in the repository root:
#     bash scripts/gpu_build.sh [--bundle .gpu-bundle/debian-dev.tgz] [--build-dir build-gpu] [--no-tests]
# OpenCV is not in the bundle (its dependency closure is about 300 MB), so it is built with
# HISLAM_WITH_OPENCV=OFF: every target except video-file reading builds.
set -euo pipefail
cd "$(dirname "$0")/.."
bundle=.gpu-bundle/debian-dev.tgz
build_dir=build-gpu
run_tests=1
while [ $# -gt 0 ]; do
  case "$1" in
    --bundle) bundle=$2; shift 2 ;;
    --build-dir) build_dir=$2; shift 2 ;;
    --no-tests) run_tests=0; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done

if [ -f "$bundle" ]; then
  tar xzf "$bundle" -C /
elif [ ! -f /usr/lib/x86_64-linux-gnu/cmake/absl/abslConfig.cmake ]; then
  echo "no $bundle and no Debian development files: run ../shared/tools/gpu-bundle.sh .gpu-bundle first" >&2
  exit 1
fi
torch_prefix=$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')
cxx11_abi=$(python3 -c 'import torch; print(int(torch._C._GLIBCXX_USE_CXX11_ABI))')
if [ "$cxx11_abi" != "1" ]; then
  echo "this torch uses the pre-C++11 ABI; the Debian libraries need the C++11 ABI" >&2
  exit 1
fi
nvcc_path=$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$torch_prefix" \
  -DCMAKE_CUDA_COMPILER="$nvcc_path" \
  -DHISLAM_WITH_CUDA=ON -DHISLAM_WITH_OPENCV=OFF
cmake --build "$build_dir" --parallel "$(nproc)"
if [ "$run_tests" = 1 ]; then
  ctest --test-dir "$build_dir" --output-on-failure --parallel "${HISLAM_TEST_JOBS:-8}"
fi
