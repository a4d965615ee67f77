// hislam_bench_pose_graph: Sim(3) pose-graph optimisation (the pose-graph part of the loop-closure PGBA)
// on a drifted loop.
//
//   hislam_bench_pose_graph [keyframes ... (default 100 300 1000)]
//
// Graph per size n: keyframes on a 2 m circle; relative-pose factors from every keyframe to its next three
// carry a per-step Sim(3) drift (0.5 % scale, 0.1 degrees, 2 mm), the estimate is chained from the k -> k+1
// ones; ten exact loop factors join the last keyframes to the first. Printed per size (`key value` lines):
//   pose_graph_<n>_ms            OptimizeSim3PoseGraph wall time (best of 3)
//   pose_graph_<n>_iterations    solver iterations
//   pose_graph_<n>_factors       factors in the graph
//   pose_graph_<n>_scale_error   worst |scale - 1| afterwards (before: exp(0.005 (n - 1)) - 1)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <vector>

#include "common/backend/sim3_pose_graph.h"

namespace {

using hislam::RelativeSim3Factor;
using hislam::Sim3d;

std::vector<Sim3d> Circle(int n) {
  std::vector<Sim3d> poses;
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * M_PI * k / n;
    const Eigen::Vector3d position(2.0 * std::cos(angle), 2.0 * std::sin(angle), 0.0);
    const Eigen::Vector3d z = -position.normalized();
    const Eigen::Vector3d x = Eigen::Vector3d(0, 0, -1).cross(z).normalized();
    Eigen::Matrix3d r;
    r << x, z.cross(x), z;
    poses.emplace_back(hislam::So3d::FromMatrix(r), position, 1.0);
  }
  return poses;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes;
  for (int a = 1; a < argc; ++a) sizes.push_back(std::atoi(argv[a]));
  if (sizes.empty()) sizes = {100, 300, 1000};
  for (const int n : sizes) {
    if (n < 20) {
      std::fprintf(stderr, "usage: hislam_bench_pose_graph [keyframes >= 20 ...]\n");
      return 2;
    }
    const std::vector<Sim3d> truth = Circle(n);
    Eigen::Matrix<double, 7, 1> bias;
    bias << 0.002, 0.0, 0.0, 0.0, 0.0017, 0.0, 0.005;
    std::vector<RelativeSim3Factor> factors;
    std::vector<Sim3d> estimate = {truth[0]};
    for (int k = 0; k + 1 < n; ++k) {
      for (int step = 1; step <= 3 && k + step < n; ++step) {
        Sim3d drift;
        for (int s = 0; s < step; ++s) drift = drift * Sim3d::Exp(bias);
        RelativeSim3Factor f;
        f.i = k;
        f.j = k + step;
        f.measured_i_from_j = truth[k].Inverse() * truth[k + step] * drift;
        factors.push_back(f);
        if (step == 1) estimate.push_back(estimate.back() * f.measured_i_from_j);
      }
    }
    for (int k = 0; k < 10; ++k) {
      RelativeSim3Factor loop;
      loop.i = n - 1 - k;
      loop.j = k;
      loop.measured_i_from_j = truth[loop.i].Inverse() * truth[loop.j];
      loop.information *= 10.0;
      factors.push_back(loop);
    }
    double best_ms = std::numeric_limits<double>::infinity();
    hislam::Sim3PoseGraphSummary summary;
    std::vector<Sim3d> poses;
    for (int repeat = 0; repeat < 3; ++repeat) {
      poses = estimate;
      auto result = hislam::OptimizeSim3PoseGraph(factors, {0}, hislam::Sim3PoseGraphOptions{}, &poses);
      if (!result.ok()) {
        std::fprintf(stderr, "hislam_bench_pose_graph: %s\n", std::string(result.status().message()).c_str());
        return 1;
      }
      summary = *result;
      best_ms = std::min(best_ms, 1e3 * summary.seconds);
    }
    double scale_error = 0.0;
    for (const Sim3d& p : poses) scale_error = std::max(scale_error, std::abs(p.scale() - 1.0));
    std::printf("pose_graph_%d_ms %.3f\n", n, best_ms);
    std::printf("pose_graph_%d_iterations %d\n", n, summary.iterations);
    std::printf("pose_graph_%d_factors %zu\n", n, factors.size());
    std::printf("pose_graph_%d_scale_error %.5f\n", n, scale_error);
  }
  return 0;
}
