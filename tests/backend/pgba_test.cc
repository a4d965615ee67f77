#include "common/backend/pgba.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_format.h"
#include "common/geometry/lie_tensor.h"
#include "tests/test_util/box_loop_scene.h"

namespace hislam {
namespace {

using testing::BoxLoopScene;
using testing::BoxLoopSceneOptions;
using testing::MakeBoxLoopScene;

BoxLoopScene MakeLoopScene(int n, const Eigen::Matrix<double, 7, 1>& drift) {
  BoxLoopSceneOptions options;
  options.keyframes = n;
  options.drift = drift;
  return MakeBoxLoopScene(options);
}

TEST(PgbaTest, RemovesASim3DriftAroundALoop) {
  const int n = 24;
  Eigen::Matrix<double, 7, 1> drift;
  drift << 0.15, -0.1, 0.05, 0.0, 0.0, 0.06, std::log(1.25);  // 15-18 cm, 3.4 degrees, 25 % scale
  const BoxLoopScene scene = MakeLoopScene(n, drift);
  auto result = RunPgba(scene.problem);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->num_factors, 2 * (n - 1));
  EXPECT_EQ(result->num_loop_edges, 2);
  EXPECT_LT(result->reprojection_cost_after, 0.01 * result->reprojection_cost_before);
  double worst_translation = 0.0, worst_rotation_deg = 0.0, worst_scale = 0.0, drifted_translation = 0.0;
  for (int k = 0; k < n; ++k) {
    const Sim3d& estimate = result->world_from_camera[k];
    worst_translation =
        std::max(worst_translation, (estimate.translation() - scene.truth[k].translation()).norm());
    worst_rotation_deg =
        std::max(worst_rotation_deg,
                 (estimate.rotation().Inverse() * scene.truth[k].rotation()).Log().norm() * 180.0 / M_PI);
    // The corrected depths are the drifted ones times the estimate's scale: the truth needs 1 / s_k.
    worst_scale = std::max(worst_scale, std::abs(estimate.scale() * scene.drift_scale[k] - 1.0));
    const Sim3d drifted = Sim3d::Exp(drift * (static_cast<double>(k) / (n - 1))) * Sim3d(scene.truth[k]);
    drifted_translation =
        std::max(drifted_translation, (drifted.translation() - scene.truth[k].translation()).norm());
  }
  RecordProperty("worst_translation_m", absl::StrFormat("%.3g", worst_translation));
  RecordProperty("worst_rotation_deg", absl::StrFormat("%.3g", worst_rotation_deg));
  RecordProperty("worst_scale_error", absl::StrFormat("%.3g", worst_scale));
  RecordProperty("iterations", result->solver.iterations);
  EXPECT_GT(drifted_translation, 0.15);
  // The relative-pose factors claim "relative scale 1" with a little information (relative_pose_factor.h),
  // which this drift (consistent depth scalings) violates along the chain: measured 6.4 mm, 0.04 degrees,
  // 0.95 % left of 32 cm and 25 %.
  EXPECT_LT(worst_translation, 0.01) << "drifted by up to " << drifted_translation;
  EXPECT_LT(worst_rotation_deg, 0.2);
  EXPECT_LT(worst_scale, 0.01);

  // Without that claim the loop terms and the translations remove the drift exactly.
  PgbaOptions exact;
  exact.relative_pose.scale_information_from_rotation = 0.0;
  auto free_scale = RunPgba(scene.problem, exact);
  ASSERT_TRUE(free_scale.ok()) << free_scale.status();
  for (int k = 0; k < n; ++k) {
    EXPECT_LT((free_scale->world_from_camera[k].translation() - scene.truth[k].translation()).norm(), 1e-6);
    EXPECT_NEAR(free_scale->world_from_camera[k].scale() * scene.drift_scale[k], 1.0, 1e-6);
  }
}

TEST(PgbaTest, LeavesAConsistentEstimateWhereItIs) {
  const BoxLoopScene scene = MakeLoopScene(12, Eigen::Matrix<double, 7, 1>::Zero());
  auto result = RunPgba(scene.problem);
  ASSERT_TRUE(result.ok()) << result.status();
  for (int k = 0; k < 12; ++k) {
    EXPECT_LT((result->world_from_camera[k].translation() - scene.truth[k].translation()).norm(), 1e-4);
    EXPECT_NEAR(result->world_from_camera[k].scale(), 1.0, 1e-4);
  }
}

TEST(PgbaTest, RefusesProblemsWithoutUsableLoopEdges) {
  BoxLoopScene scene = MakeLoopScene(6, Eigen::Matrix<double, 7, 1>::Zero());
  PgbaProblem no_loops = scene.problem;
  no_loops.loop_edges = PgbaEdges();
  EXPECT_EQ(RunPgba(no_loops).status().code(), absl::StatusCode::kInvalidArgument);
  PgbaProblem unweighted = scene.problem;
  unweighted.loop_edges.weights = torch::zeros_like(unweighted.loop_edges.weights);
  EXPECT_EQ(RunPgba(unweighted).status().code(), absl::StatusCode::kFailedPrecondition);
  PgbaProblem bad_index = scene.problem;
  bad_index.loop_edges.jj[0] = 6;
  EXPECT_EQ(RunPgba(bad_index).status().code(), absl::StatusCode::kInvalidArgument);
  PgbaProblem bad_shape = scene.problem;
  bad_shape.factor_edges.targets = bad_shape.factor_edges.targets.narrow(1, 0, 5);
  EXPECT_EQ(RunPgba(bad_shape).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hislam
