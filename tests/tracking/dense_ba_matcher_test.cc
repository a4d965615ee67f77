// Dense BA on the weight-free matcher's targets, started at ground truth: the joint minimum must stay near
// it. This checks that matcher and BA agree on the geometry (pixel conventions, 1/8 grid, intrinsics) and
// that the robust loss keeps the matcher's outliers from biasing the solution.
#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "common/eval/trajectory_metrics.h"
#include "common/geometry/lie_tensor.h"
#include "common/synth/sequence.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/dense_ba.h"
#include "tests/test_util/synth_inverse_depth.h"

namespace hislam {
namespace {

TEST(DenseBaMatcherTest, StaysNearGroundTruthOnMatcherTargetsWithRobustLoss) {
  constexpr int kWidth = 256, kHeight = 192, h = kHeight / 8, w = kWidth / 8;
  SynthOptions synth;
  synth.seed = 7;
  synth.num_frames = 300;
  synth.camera.width = kWidth;
  synth.camera.height = kHeight;
  synth.scene.texel_size_m = 0.01;
  auto sequence_or = SyntheticSequence::Create(synth);
  ASSERT_TRUE(sequence_or.ok()) << sequence_or.status();
  const SyntheticSequence& sequence = **sequence_or;
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  const std::vector<int> frames = {0, 3, 6, 9, 12, 15};
  const int64_t n = static_cast<int64_t>(frames.size());
  auto matcher_or = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher_or.ok());
  CorrelationMatcher& matcher = **matcher_or;

  // Ground truth: poses, and inverse depth through each 1/8 pixel's full-resolution centre (8x + 3.5).
  std::vector<FrameFeatures> features;
  std::vector<Se3d> world_from_camera, camera_from_world;
  torch::Tensor disps = torch::zeros({n, h, w}, torch::kDouble);
  for (int64_t a = 0; a < n; ++a) {
    auto frame = sequence.RenderFrame(frames[a]);
    ASSERT_TRUE(frame.ok());
    world_from_camera.push_back(frame->world_from_camera);
    camera_from_world.push_back(frame->world_from_camera.Inverse());
    const torch::Tensor image =
        torch::from_blob(frame->rgb.pixels.data(), {kHeight, kWidth, 3}, torch::kByte).permute({2, 0, 1});
    auto f = matcher.ComputeFeatures(image.contiguous());
    ASSERT_TRUE(f.ok());
    features.push_back(*std::move(f));
    disps[a].copy_(testing::GroundTruthInverseDepth8(sequence, frame->world_from_camera, h, w));
  }
  const torch::Tensor poses = lie::Se3ToTensor(camera_from_world, torch::kFloat64);
  std::vector<int64_t> ii, jj;
  for (int64_t a = 0; a < n; ++a) {
    for (int64_t b = 0; b < n; ++b) {
      if (a != b && std::abs(a - b) <= 2) {
        ii.push_back(a);
        jj.push_back(b);
      }
    }
  }
  const int64_t e = static_cast<int64_t>(ii.size());
  DenseBaProblem problem;
  problem.intrinsics = torch::tensor(
      {k.fx / 8.0, k.fy / 8.0, (k.cx + 0.5) / 8.0 - 0.5, (k.cy + 0.5) / 8.0 - 0.5}, torch::kFloat64);
  problem.ii = torch::tensor(ii, torch::kInt64);
  problem.jj = torch::tensor(jj, torch::kInt64);
  // The ground-truth reprojection (residual against zero targets) is where the matcher searches.
  problem.targets = torch::zeros({e, h, w, 2}, torch::kFloat64);
  problem.weights = torch::ones_like(problem.targets);
  DenseBaOptions plain;
  plain.robust_loss = DenseBaOptions::RobustLoss::kNone;
  DenseBaState truth{poses.clone(), disps.clone()};
  DenseBaLinearization at_truth;
  ASSERT_TRUE(LinearizeDenseBa(problem, plain, truth, &at_truth).ok());
  const torch::Tensor coords = (-at_truth.residuals).view({e, h, w, 2});
  std::vector<const FrameFeatures*> table;
  for (const FrameFeatures& f : features) table.push_back(&f);
  auto match =
      matcher.Match(MatchRequest{problem.ii, problem.jj, coords.to(torch::kFloat32), torch::Tensor()}, table);
  ASSERT_TRUE(match.ok()) << match.status();
  problem.targets = match->targets.to(torch::kFloat64);
  problem.weights = match->weights.to(torch::kFloat64);

  auto ate = [&](const DenseBaOptions& options) {
    DenseBaState state{poses.clone(), disps.clone()};
    EXPECT_TRUE(DenseBundleAdjust(problem, options, &state).ok());
    auto estimate = lie::Se3FromTensor(state.poses);
    Trajectory reference, estimated;
    for (int64_t a = 0; a < n; ++a) {
      reference.push_back({a * 1000000000LL, world_from_camera[a]});
      estimated.push_back({a * 1000000000LL, (*estimate)[a].Inverse()});
    }
    auto evaluation = EvaluateTrajectory(reference, estimated);
    EXPECT_TRUE(evaluation.ok());
    return evaluation.ok() ? evaluation->ate_m.rmse : 1e9;
  };
  DenseBaOptions robust;
  robust.iterations = 6;
  robust.num_fixed_poses = 1;
  DenseBaOptions least_squares = robust;
  least_squares.robust_loss = DenseBaOptions::RobustLoss::kNone;
  const double robust_ate = ate(robust), least_squares_ate = ate(least_squares);
  std::printf(
      "[dense ba on matcher targets] %lld edges: ATE from ground truth, robust %.4f m, least squares %.4f "
      "m\n",
      static_cast<long long>(e), robust_ate, least_squares_ate);
  // Measured: robust 1.9 mm, least squares 22 mm over a 0.45 m arc.
  EXPECT_LT(robust_ate, 0.004);
  EXPECT_LT(robust_ate, least_squares_ate);
}

}  // namespace
}  // namespace hislam
