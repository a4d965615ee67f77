#include "common/backend/sim3_pose_graph.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace hislam {
namespace {

// Cameras on a circle of radius 2 m looking at its centre, one per 6 degrees: a loop of n keyframes.
std::vector<Sim3d> CirclePoses(int n) {
  std::vector<Sim3d> poses;
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * M_PI * k / n;
    const Eigen::Vector3d position(2.0 * std::cos(angle), 2.0 * std::sin(angle), 0.1 * std::sin(3.0 * angle));
    // Camera z towards the centre, y down (world z up).
    const Eigen::Vector3d z = -position.normalized();
    const Eigen::Vector3d down(0, 0, -1);
    const Eigen::Vector3d x = down.cross(z).normalized();
    Eigen::Matrix3d r;
    r << x, z.cross(x), z;  // columns: camera axes in the world
    poses.emplace_back(So3d::FromMatrix(r), position, 1.0);
  }
  return poses;
}

double RotationErrorDegrees(const Sim3d& a, const Sim3d& b) {
  return (a.rotation().Inverse() * b.rotation()).Log().norm() * 180.0 / M_PI;
}

struct DriftedGraph {
  std::vector<Sim3d> truth;
  std::vector<Sim3d> estimate;  // chained from the drifted odometry, as a monocular frontend leaves it
  std::vector<RelativeSim3Factor> factors;
};

// Odometry factors k -> k+1 carry a per-step Sim(3) bias (scale 1.2 % per step, 0.25 degrees of yaw, 5 mm
// sideways) and the estimate is chained from them, so the estimate agrees with every odometry factor and
// carries the whole drift (scale 2x after a lap). Loop factors between the last keyframes and the first
// ones are exact, as dense correspondences of a revisit give them, and weigh more.
DriftedGraph MakeDriftedLoop(int n) {
  DriftedGraph g;
  g.truth = CirclePoses(n);
  Eigen::Matrix<double, 7, 1> bias;
  bias << 0.005, 0.0, 0.0, 0.0, 0.0044, 0.0, 0.012;
  const Sim3d drift = Sim3d::Exp(bias);
  g.estimate.push_back(g.truth[0]);
  for (int k = 0; k + 1 < n; ++k) {
    RelativeSim3Factor f;
    f.i = k;
    f.j = k + 1;
    f.measured_i_from_j = g.truth[k].Inverse() * g.truth[k + 1] * drift;
    g.factors.push_back(f);
    g.estimate.push_back(g.estimate.back() * f.measured_i_from_j);
  }
  for (int k = 0; k < 3; ++k) {
    RelativeSim3Factor loop;
    loop.i = n - 1 - k;
    loop.j = k;
    loop.measured_i_from_j = g.truth[loop.i].Inverse() * g.truth[loop.j];
    loop.information *= 10.0;
    g.factors.push_back(loop);
  }
  return g;
}

TEST(Sim3PoseGraphTest, RemovesAKnownScaleDriftThroughLoopFactors) {
  DriftedGraph g = MakeDriftedLoop(60);
  // Before: the last keyframe's scale is off by exp(59 * 0.012) = 2x.
  EXPECT_GT(g.estimate.back().scale(), 1.9);
  std::vector<Sim3d> poses = g.estimate;
  auto summary = OptimizeSim3PoseGraph(g.factors, {0}, Sim3PoseGraphOptions{}, &poses);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_TRUE(summary->converged);
  EXPECT_LT(summary->final_cost, 1e-3 * summary->initial_cost);

  double worst_scale = 0.0, worst_rotation = 0.0, worst_position = 0.0, worst_position_before = 0.0;
  for (size_t k = 0; k < poses.size(); ++k) {
    worst_scale = std::max(worst_scale, std::abs(poses[k].scale() - 1.0));
    worst_rotation = std::max(worst_rotation, RotationErrorDegrees(poses[k], g.truth[k]));
    worst_position = std::max(worst_position, (poses[k].translation() - g.truth[k].translation()).norm());
    worst_position_before =
        std::max(worst_position_before, (g.estimate[k].translation() - g.truth[k].translation()).norm());
  }
  // The loop spreads the closure error evenly over the odometry factors, which takes the per-step bias out.
  EXPECT_LT(worst_scale, 0.01);
  EXPECT_LT(worst_rotation, 1.0);
  EXPECT_LT(worst_position, 0.1 * worst_position_before);
  std::printf("scale error %.4f rotation %.3f deg position %.3f m (before %.3f m), %d iterations, %.1f ms\n",
              worst_scale, worst_rotation, worst_position, worst_position_before, summary->iterations,
              1e3 * summary->seconds);
}

TEST(Sim3PoseGraphTest, KeepsPosesThatAgreeWithEveryFactor) {
  const std::vector<Sim3d> truth = CirclePoses(20);
  std::vector<RelativeSim3Factor> factors;
  for (int k = 0; k + 1 < 20; ++k) factors.push_back({k, k + 1, truth[k].Inverse() * truth[k + 1]});
  factors.push_back({19, 0, truth[19].Inverse() * truth[0]});
  std::vector<Sim3d> poses = truth;
  auto summary = OptimizeSim3PoseGraph(factors, {0}, Sim3PoseGraphOptions{}, &poses);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_LT(summary->initial_cost, 1e-20);
  for (int k = 0; k < 20; ++k) {
    EXPECT_LT((poses[k].translation() - truth[k].translation()).norm(), 1e-9);
    EXPECT_NEAR(poses[k].scale(), 1.0, 1e-9);
  }
}

TEST(Sim3PoseGraphTest, HoldsFixedNodesAndNeverRaisesTheCost) {
  DriftedGraph g = MakeDriftedLoop(30);
  std::vector<Sim3d> poses = g.estimate;
  auto summary = OptimizeSim3PoseGraph(g.factors, {0, 10}, Sim3PoseGraphOptions{}, &poses);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_LE(summary->final_cost, summary->initial_cost);
  EXPECT_LT(summary->final_cost, summary->initial_cost);
  for (const int k : {0, 10}) {
    EXPECT_EQ(poses[k].translation(), g.estimate[k].translation());
    EXPECT_EQ(poses[k].scale(), g.estimate[k].scale());
  }
  // One iteration: still not worse.
  Sim3PoseGraphOptions one;
  one.max_iterations = 1;
  poses = g.estimate;
  summary = OptimizeSim3PoseGraph(g.factors, {0}, one, &poses);
  ASSERT_TRUE(summary.ok());
  EXPECT_EQ(summary->iterations, 1);
  EXPECT_LE(summary->final_cost, summary->initial_cost);
}

TEST(Sim3PoseGraphTest, RejectsBadGraphsAndLeavesPosesAlone) {
  const std::vector<Sim3d> truth = CirclePoses(5);
  std::vector<Sim3d> poses = truth;
  const Sim3PoseGraphOptions options;
  const std::vector<RelativeSim3Factor> good = {{0, 1, truth[0].Inverse() * truth[1]}};
  EXPECT_EQ(OptimizeSim3PoseGraph(good, {}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OptimizeSim3PoseGraph(good, {7}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OptimizeSim3PoseGraph({{0, 9, Sim3d()}}, {0}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OptimizeSim3PoseGraph({{2, 2, Sim3d()}}, {0}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  RelativeSim3Factor bad_measurement{0, 1, Sim3d(So3d(), Eigen::Vector3d(nan, 0, 0), 1.0)};
  EXPECT_EQ(OptimizeSim3PoseGraph({bad_measurement}, {0}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  RelativeSim3Factor bad_information{0, 1, Sim3d()};
  bad_information.information(0, 1) = 5.0;  // not symmetric
  EXPECT_EQ(OptimizeSim3PoseGraph({bad_information}, {0}, options, &poses).status().code(),
            absl::StatusCode::kInvalidArgument);
  Sim3PoseGraphOptions no_iterations;
  no_iterations.max_iterations = 0;
  EXPECT_FALSE(OptimizeSim3PoseGraph(good, {0}, no_iterations, &poses).ok());
  EXPECT_FALSE(OptimizeSim3PoseGraph(good, {0}, options, nullptr).ok());
  for (int k = 0; k < 5; ++k) EXPECT_EQ(poses[k].translation(), truth[k].translation());
}

}  // namespace
}  // namespace hislam
