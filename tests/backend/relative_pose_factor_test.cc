#include "common/backend/relative_pose_factor.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "common/geometry/lie_tensor.h"

namespace hislam {
namespace {

struct PairData {
  torch::Tensor intrinsics, inverse_depth, targets, weights;
};

// Keyframe i at the origin sees a slanted plane (depth 1.5-2.5 m) on a 30x40 grid; the targets are the exact
// reprojections into camera j (camera_j_from_camera_i = truth) plus Gaussian noise of noise_px.
PairData MakePair(const Se3d& truth, double noise_px, uint32_t seed) {
  const int h = 30, w = 40;
  const double fx = 32.0, fy = 32.0, cx = 19.5, cy = 14.5;
  PairData d;
  d.intrinsics = torch::tensor({fx, fy, cx, cy}, torch::kFloat64);
  d.inverse_depth = torch::empty({h, w}, torch::kFloat64);
  d.targets = torch::empty({h, w, 2}, torch::kFloat64);
  d.weights = torch::ones({h, w, 2}, torch::kFloat64);
  auto disp = d.inverse_depth.accessor<double, 2>();
  auto target = d.targets.accessor<double, 3>();
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_px);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const double depth = 1.5 + static_cast<double>(u) / w;
      disp[v][u] = 1.0 / depth;
      const Eigen::Vector3d x((u - cx) / fx * depth, (v - cy) / fy * depth, depth);
      const Eigen::Vector3d y = truth * x;
      target[v][u][0] = fx * y.x() / y.z() + cx + noise(rng);
      target[v][u][1] = fy * y.y() / y.z() + cy + noise(rng);
    }
  }
  return d;
}

RelativePoseFactorOptions PlainLeastSquares() {
  RelativePoseFactorOptions options;
  options.ba.robust_loss = DenseBaOptions::RobustLoss::kNone;
  return options;
}

TEST(RelativePoseFactorTest, RecoversTheRelativePoseFromDenseTargets) {
  const Se3d truth(So3d::Exp(Eigen::Vector3d(0.02, -0.05, 0.01)), Eigen::Vector3d(0.15, -0.03, 0.05));
  const PairData d = MakePair(truth, 0.05, 1);
  // Start from a pose off by a few centimetres and degrees.
  const Se3d start =
      Se3d::Exp((Eigen::Matrix<double, 6, 1>() << 0.03, 0.02, -0.02, 0.02, 0.01, 0.0).finished()) * truth;
  auto result = EstimateRelativePoseFactor(d.intrinsics, d.inverse_depth, d.targets, d.weights,
                                           lie::Se3ToTensor(Se3d()), lie::Se3ToTensor(start), 3, 7,
                                           PlainLeastSquares());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->factor.i, 3);
  EXPECT_EQ(result->factor.j, 7);
  EXPECT_EQ(result->observations, 30 * 40 * 2);
  // measured camera_i_from_camera_j = truth^-1 (camera i is the world here).
  const Sim3d expected(truth.Inverse());
  const Eigen::Matrix<double, 7, 1> error = (expected.Inverse() * result->factor.measured_i_from_j).Log();
  EXPECT_LT(error.head<3>().norm(), 2e-3);
  EXPECT_LT(error.segment<3>(3).norm(), 2e-3);
  EXPECT_DOUBLE_EQ(result->factor.measured_i_from_j.scale(), 1.0);
  // Information: symmetric positive definite (the scale row at its floor).
  const Eigen::Matrix<double, 7, 7> info = result->factor.information;
  EXPECT_LT((info - info.transpose()).cwiseAbs().maxCoeff(), 1e-9 * info.cwiseAbs().maxCoeff());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 7, 7>> eigen(info);
  EXPECT_GT(eigen.eigenvalues().minCoeff(), 0.0);
}

TEST(RelativePoseFactorTest, CovarianceGrowsWithTheSquaredNoise) {
  const Se3d truth(So3d::Exp(Eigen::Vector3d(0.0, 0.03, 0.0)), Eigen::Vector3d(0.1, 0.0, 0.02));
  double trace[2];
  for (int k = 0; k < 2; ++k) {
    const PairData d = MakePair(truth, k == 0 ? 0.05 : 0.2, 2);
    auto result = EstimateRelativePoseFactor(d.intrinsics, d.inverse_depth, d.targets, d.weights,
                                             lie::Se3ToTensor(Se3d()), lie::Se3ToTensor(truth), 0, 1,
                                             PlainLeastSquares());
    ASSERT_TRUE(result.ok()) << result.status();
    trace[k] = result->covariance.trace();
  }
  // 4x the noise: 16x the weighted residual sum, the same normal matrix.
  EXPECT_NEAR(trace[1] / trace[0], 16.0, 3.0);
}

TEST(RelativePoseFactorTest, RefusesEdgesWithoutEnoughWeightAndBadShapes) {
  const Se3d truth(So3d(), Eigen::Vector3d(0.1, 0.0, 0.0));
  PairData d = MakePair(truth, 0.05, 3);
  const torch::Tensor none = torch::zeros_like(d.weights);
  EXPECT_EQ(EstimateRelativePoseFactor(d.intrinsics, d.inverse_depth, d.targets, none,
                                       lie::Se3ToTensor(Se3d()), lie::Se3ToTensor(truth), 0, 1)
                .status()
                .code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(EstimateRelativePoseFactor(d.intrinsics, d.inverse_depth, d.targets.narrow(0, 0, 10), d.weights,
                                       lie::Se3ToTensor(Se3d()), lie::Se3ToTensor(truth), 0, 1)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  RelativePoseFactorOptions bad;
  bad.min_observations = 3;
  EXPECT_FALSE(EstimateRelativePoseFactor(d.intrinsics, d.inverse_depth, d.targets, d.weights,
                                          lie::Se3ToTensor(Se3d()), lie::Se3ToTensor(truth), 0, 1, bad)
                   .ok());
}

TEST(RelativePoseFactorTest, BatchesEdgesAndKeepsAFailingEdgeToItself) {
  const Se3d truth_a(So3d::Exp(Eigen::Vector3d(0.01, 0.02, 0.0)), Eigen::Vector3d(0.12, 0.01, 0.03));
  const Se3d truth_b(So3d::Exp(Eigen::Vector3d(0.0, -0.03, 0.01)), Eigen::Vector3d(-0.08, 0.02, 0.0));
  const PairData a = MakePair(truth_a, 0.05, 4), b = MakePair(truth_b, 0.05, 5);
  // Edge 1 has no weight at all: it fails alone, edges 0 and 2 come out as they do one by one.
  const torch::Tensor targets = torch::stack({a.targets, b.targets, b.targets});
  const torch::Tensor weights = torch::stack({a.weights, torch::zeros_like(b.weights), b.weights});
  const torch::Tensor disps = torch::stack({a.inverse_depth, b.inverse_depth, b.inverse_depth});
  const torch::Tensor origin = lie::Se3ToTensor(Se3d()).unsqueeze(0).repeat({3, 1});
  const torch::Tensor starts =
      torch::stack({lie::Se3ToTensor(truth_a), lie::Se3ToTensor(truth_b), lie::Se3ToTensor(truth_b)});
  auto batch = EstimateRelativePoseFactors(a.intrinsics, disps, targets, weights, origin, starts, {0, 1, 2},
                                           {10, 11, 12}, PlainLeastSquares());
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), 3u);
  EXPECT_EQ((*batch)[1].status().code(), absl::StatusCode::kFailedPrecondition);
  for (const int k : {0, 2}) {
    ASSERT_TRUE((*batch)[k].ok()) << (*batch)[k].status();
    const PairData& d = k == 0 ? a : b;
    auto alone = EstimateRelativePoseFactor(
        d.intrinsics, d.inverse_depth, d.targets, d.weights, lie::Se3ToTensor(Se3d()),
        lie::Se3ToTensor(k == 0 ? truth_a : truth_b), k, 10 + k, PlainLeastSquares());
    ASSERT_TRUE(alone.ok()) << alone.status();
    EXPECT_EQ((*batch)[k]->factor.j, 10 + k);
    EXPECT_LT(
        ((*batch)[k]->factor.measured_i_from_j.translation() - alone->factor.measured_i_from_j.translation())
            .norm(),
        1e-9);
    EXPECT_NEAR((*batch)[k]->weighted_residual, alone->weighted_residual,
                1e-9 * alone->weighted_residual + 1e-12);
  }
}

}  // namespace
}  // namespace hislam
