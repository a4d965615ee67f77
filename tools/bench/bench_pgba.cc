// hislam_bench_pgba: the loop-closure PGBA (paper Eq. 6; common/backend/pgba.h) on drifted loops of a box
// room with exact measurements (tests/test_util/box_loop_scene.h), CPU or CUDA.
//
//   hislam_bench_pgba [--device cpu|cuda] [--keyframes 50 100 200] [--height 48 --width 64] [--repeats 3]
//
// Per size n: n keyframes, relative-pose factors from each keyframe to its next 2 (both directions: 4n
// frontend edges), 5 loop pairs (10 dense loop edges), a drift of 15 cm / 3.4 degrees / 25 % scale over the
// loop, the 1/8 grid h x w in float32. Printed per size (`key value` lines, best of --repeats):
//   pgba_<n>_ms             RunPgba wall time (factor fits + Levenberg-Marquardt)
//   pgba_<n>_factor_ms      of which the relative-pose fits of the frontend and loop edges
//   pgba_<n>_iterations     solver iterations
//   pgba_<n>_max_error_m    worst keyframe position error afterwards (before: pgba_<n>_drift_m)
#include <torch/cuda.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "common/backend/pgba.h"
#include "common/core/allocator.h"
#include "tests/test_util/box_loop_scene.h"

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  CLI::App app{"Loop-closure PGBA timing on drifted loops"};
  std::string device_name = "cpu";
  std::vector<int> sizes = {50, 100, 200};
  int height = 48, width = 64, repeats = 3;
  app.add_option("--device", device_name, "cpu or cuda")->capture_default_str();
  app.add_option("--keyframes", sizes, "loop sizes")->capture_default_str();
  app.add_option("--height", height, "1/8 grid height")->capture_default_str();
  app.add_option("--width", width, "1/8 grid width")->capture_default_str();
  app.add_option("--repeats", repeats, "runs per size (the best is printed)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (device_name != "cpu" && !torch::cuda::is_available()) {
    std::fprintf(stderr, "hislam_bench_pgba: CUDA is not available\n");
    return 1;
  }
  const torch::Device device(device_name == "cpu" ? torch::kCPU : torch::kCUDA);
  std::printf("device %s\n", device.str().c_str());
  for (const int n : sizes) {
    hislam::testing::BoxLoopSceneOptions options;
    options.keyframes = n;
    options.height = height;
    options.width = width;
    options.focal = 0.6 * width;
    options.chain_neighbours = 2;
    options.loop_pairs = 5;
    options.drift << 0.15, -0.1, 0.05, 0.0, 0.0, 0.06, std::log(1.25);
    options.device = device;
    options.dtype = torch::kFloat32;
    const hislam::testing::BoxLoopScene scene = hislam::testing::MakeBoxLoopScene(options);
    double best_ms = std::numeric_limits<double>::infinity(), factor_ms = 0.0, error = 0.0, drift = 0.0;
    int iterations = 0;
    for (int r = 0; r < repeats; ++r) {
      auto result = hislam::RunPgba(scene.problem);
      if (!result.ok()) {
        std::fprintf(stderr, "hislam_bench_pgba: %s\n", std::string(result.status().message()).c_str());
        return 1;
      }
      if (result->seconds * 1e3 < best_ms) {
        best_ms = result->seconds * 1e3;
        factor_ms = result->factor_seconds * 1e3;
        iterations = result->solver.iterations;
        error = 0.0;
        drift = 0.0;
        auto before = hislam::lie::Se3FromTensor(scene.problem.camera_from_world);
        for (int k = 0; k < n; ++k) {
          error = std::max(
              error, (result->world_from_camera[k].translation() - scene.truth[k].translation()).norm());
          drift =
              std::max(drift, ((*before)[k].Inverse().translation() - scene.truth[k].translation()).norm());
        }
      }
    }
    std::printf(
        "pgba_%d_ms %.1f\npgba_%d_factor_ms %.1f\npgba_%d_iterations %d\npgba_%d_drift_m %.4f\n"
        "pgba_%d_max_error_m %.5f\n",
        n, best_ms, n, factor_ms, n, iterations, n, drift, n, error);
  }
  return 0;
}
