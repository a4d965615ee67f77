#include "common/tracking/two_view_geometry.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/camera/projection_tensor.h"

namespace hislam {
namespace {

// A 40x30 grid at 1/8 of a 320x240 camera with a 70 degree horizontal field of view.
constexpr int64_t kWidth = 40, kHeight = 30;
const double kFocal = 0.5 * kWidth / std::tan(35.0 * M_PI / 180.0);

torch::Tensor Intrinsics() {
  return torch::tensor({kFocal, kFocal, 0.5 * (kWidth - 1), 0.5 * (kHeight - 1)}, torch::kFloat64);
}

// Correspondences of the grid of the first view, a room-like scene (depths 1.5-4.5 m, smooth), seen from
// second_from_first; pixels whose point leaves the second image or goes behind it get weight 0.
struct Correspondences {
  torch::Tensor targets, weights, depth;
};

Correspondences Render(const Se3d& second_from_first, double noise_pixels, double outlier_fraction,
                       uint64_t seed) {
  at::manual_seed(seed);
  torch::Tensor grid = *PixelGrid(kHeight, kWidth, torch::kCPU, torch::kFloat64);
  const torch::Tensor u = grid.select(-1, 0), v = grid.select(-1, 1);
  const torch::Tensor depth = 3.0 + 1.2 * torch::sin(u * 0.21) * torch::cos(v * 0.17) + 0.3 * (u / kWidth);
  const torch::Tensor x = (u - 0.5 * (kWidth - 1)) / kFocal * depth;
  const torch::Tensor y = (v - 0.5 * (kHeight - 1)) / kFocal * depth;
  torch::Tensor points = torch::stack({x, y, depth}, -1).reshape({-1, 3});
  const Eigen::Matrix3d r = second_from_first.rotation().Matrix();
  const Eigen::Vector3d t = second_from_first.translation();
  const torch::Tensor rotation =
      torch::tensor({r(0, 0), r(0, 1), r(0, 2), r(1, 0), r(1, 1), r(1, 2), r(2, 0), r(2, 1), r(2, 2)},
                    torch::kFloat64)
          .reshape({3, 3});
  const torch::Tensor moved = torch::matmul(points, rotation.t()) + torch::tensor({t(0), t(1), t(2)}, torch::kFloat64);
  const torch::Tensor z = moved.select(-1, 2);
  torch::Tensor target = torch::stack({moved.select(-1, 0) / z * kFocal + 0.5 * (kWidth - 1),
                                       moved.select(-1, 1) / z * kFocal + 0.5 * (kHeight - 1)},
                                      -1)
                             .reshape({kHeight, kWidth, 2});
  target = target + noise_pixels * torch::randn_like(target);
  const torch::Tensor outlier = torch::rand({kHeight, kWidth, 1}, torch::kFloat64) < outlier_fraction;
  target = torch::where(outlier, target + 5.0 + 10.0 * torch::rand_like(target), target);
  const torch::Tensor inside = (z.reshape({kHeight, kWidth}) > 0.1) & (target.select(-1, 0) >= 0) &
                               (target.select(-1, 0) <= kWidth - 1) & (target.select(-1, 1) >= 0) &
                               (target.select(-1, 1) <= kHeight - 1);
  const torch::Tensor weights = inside.unsqueeze(-1).to(torch::kFloat64).expand({kHeight, kWidth, 2}).clone();
  return {target, weights, depth};
}

double RotationErrorDegrees(const Se3d& a, const Se3d& b) {
  return (a.rotation().Inverse() * b.rotation()).Log().norm() * 180.0 / M_PI;
}

double TranslationDirectionErrorDegrees(const Se3d& a, const Se3d& b) {
  const double c = a.translation().normalized().dot(b.translation().normalized());
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / M_PI;
}

TEST(TwoViewGeometryTest, RecoversSidewaysMotionWithYawFromNoisyMatches) {
  // The seed-11 room's hard case: 25 degrees of yaw with a mostly sideways translation (rotation and
  // translation produce similar flow; the warm-up BA from identity mixed them up).
  const Se3d truth(So3<double>::Exp(Eigen::Vector3d(0.02, 25.0 * M_PI / 180.0, 0.05)),
                   Eigen::Vector3d(-0.45, 0.08, 0.09));
  const Correspondences data = Render(truth, 0.15, 0.15, 3);
  absl::StatusOr<TwoViewGeometry> geometry =
      EstimateTwoViewGeometry(data.targets, data.weights, Intrinsics(), TwoViewOptions());
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  EXPECT_LT(RotationErrorDegrees(geometry->second_from_first, truth), 0.5);
  EXPECT_LT(TranslationDirectionErrorDegrees(geometry->second_from_first, truth), 5.0);
  EXPECT_NEAR(geometry->second_from_first.translation().norm(), 1.0, 1e-6);
  // Depth in units of the baseline: metric inverse depth = inverse depth / |t|.
  const torch::Tensor metric = geometry->inverse_depth / truth.translation().norm();
  const torch::Tensor mask = geometry->triangulated;
  ASSERT_GT(mask.sum().item<int64_t>(), 300);
  const double relative =
      ((1.0 / metric - data.depth).abs() / data.depth).masked_select(mask).median().item<double>();
  EXPECT_LT(relative, 0.05);
}

TEST(TwoViewGeometryTest, RefusesPureRotation) {
  const Se3d rotation_only(So3<double>::Exp(Eigen::Vector3d(0.0, 0.2, 0.0)), Eigen::Vector3d::Zero());
  const Correspondences data = Render(rotation_only, 0.05, 0.0, 4);
  absl::StatusOr<TwoViewGeometry> geometry =
      EstimateTwoViewGeometry(data.targets, data.weights, Intrinsics(), TwoViewOptions());
  EXPECT_TRUE(absl::IsFailedPrecondition(geometry.status())) << geometry.status();
}

TEST(TwoViewGeometryTest, RefusesPureRotationWithNoiseAndOutliers) {
  // The multi-start selection prefers parallax among nearly equal costs; a wrong rotation with a translation
  // in the bas-relief direction must still not turn a pure rotation into a baseline.
  const Se3d rotation_only(So3<double>::Exp(Eigen::Vector3d(0.0, 0.2, 0.0)), Eigen::Vector3d::Zero());
  for (uint64_t seed : {4, 7, 9}) {
    const Correspondences data = Render(rotation_only, 0.15, 0.15, seed);
    absl::StatusOr<TwoViewGeometry> geometry =
        EstimateTwoViewGeometry(data.targets, data.weights, Intrinsics(), TwoViewOptions());
    EXPECT_TRUE(absl::IsFailedPrecondition(geometry.status())) << "seed " << seed << ": " << geometry.status();
  }
}

// A real ambiguous pair (tests/tracking/data/two_view_bas_relief_pair.txt): about a hundred confident
// matches of a yawing, sideways-moving camera, where a bas-relief pose (17 instead of 25 degrees, 1.1 px of
// parallax) costs about as little as the true one. The single-start estimate returned that wrong pose.
TEST(TwoViewGeometryTest, KeepsTheTruePoseOfAnAmbiguousRealPair) {
  std::ifstream in(std::string(HISLAM_SOURCE_DIR) + "/tests/tracking/data/two_view_bas_relief_pair.txt");
  ASSERT_TRUE(in.good());
  std::vector<double> intrinsics(4), truth(6);
  torch::Tensor targets = torch::zeros({30, 40, 2}, torch::kFloat64);
  torch::Tensor weights = torch::zeros({30, 40, 2}, torch::kFloat64);
  std::string line;
  int matches = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    if (line.rfind("intrinsics", 0) == 0) {
      std::string word;
      fields >> word >> intrinsics[0] >> intrinsics[1] >> intrinsics[2] >> intrinsics[3];
    } else if (line.rfind("truth", 0) == 0) {
      std::string word;
      fields >> word;
      for (double& value : truth) fields >> value;
    } else {
      int u0 = 0, v0 = 0;
      double u1 = 0.0, v1 = 0.0, confidence = 0.0;
      fields >> u0 >> v0 >> u1 >> v1 >> confidence;
      ASSERT_TRUE(u0 >= 0 && u0 < 40 && v0 >= 0 && v0 < 30) << line;
      targets[v0][u0][0] = u1;
      targets[v0][u0][1] = v1;
      weights[v0][u0].fill_(confidence);
      ++matches;
    }
  }
  ASSERT_GT(matches, 90);
  const Se3d expected(So3<double>::Exp(Eigen::Vector3d(truth[0], truth[1], truth[2])),
                      Eigen::Vector3d(truth[3], truth[4], truth[5]));
  absl::StatusOr<TwoViewGeometry> geometry =
      EstimateTwoViewGeometry(targets, weights, torch::tensor(intrinsics, torch::kFloat64), TwoViewOptions());
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  std::printf("rotation error %.2f deg, translation direction error %.2f deg, parallax %.2f px\n",
              RotationErrorDegrees(geometry->second_from_first, expected),
              TranslationDirectionErrorDegrees(geometry->second_from_first, expected),
              geometry->median_parallax_pixels);
  EXPECT_LT(RotationErrorDegrees(geometry->second_from_first, expected), 4.0);
  EXPECT_LT(TranslationDirectionErrorDegrees(geometry->second_from_first, expected), 15.0);
  EXPECT_GT(geometry->median_parallax_pixels, 4.0);
}

TEST(TwoViewGeometryTest, RefusesTooFewConfidentMatches) {
  const Se3d truth(So3<double>::Exp(Eigen::Vector3d(0.0, 0.1, 0.0)), Eigen::Vector3d(-0.3, 0.0, 0.0));
  Correspondences data = Render(truth, 0.0, 0.0, 5);
  data.weights.zero_();
  data.weights.narrow(0, 0, 1).narrow(1, 0, 20).fill_(1.0);
  absl::StatusOr<TwoViewGeometry> geometry =
      EstimateTwoViewGeometry(data.targets, data.weights, Intrinsics(), TwoViewOptions());
  EXPECT_TRUE(absl::IsFailedPrecondition(geometry.status())) << geometry.status();
}

TEST(TwoViewGeometryTest, RejectsBadShapes) {
  const torch::Tensor targets = torch::zeros({kHeight, kWidth, 3}, torch::kFloat64);
  EXPECT_TRUE(absl::IsInvalidArgument(
      EstimateTwoViewGeometry(targets, targets, Intrinsics(), TwoViewOptions()).status()));
}

}  // namespace
}  // namespace hislam
