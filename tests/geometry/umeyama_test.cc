#include "common/geometry/umeyama.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "tests/geometry/lie_test_util.h"

namespace hislam {
namespace {

using testing_util::MaxAbsDiff;

std::vector<Eigen::Vector3d> RandomPoints(int n, std::mt19937* rng, double extent = 5.0) {
  std::uniform_real_distribution<double> uniform(-extent, extent);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) points.emplace_back(uniform(*rng), uniform(*rng), uniform(*rng));
  return points;
}

std::vector<Eigen::Vector3d> Transform(const Sim3d& target_from_source,
                                       const std::vector<Eigen::Vector3d>& points) {
  std::vector<Eigen::Vector3d> result;
  for (const Eigen::Vector3d& p : points) result.push_back(target_from_source * p);
  return result;
}

double Cost(const Sim3d& target_from_source, const std::vector<Eigen::Vector3d>& source,
            const std::vector<Eigen::Vector3d>& target) {
  double cost = 0.0;
  for (size_t i = 0; i < source.size(); ++i)
    cost += (target[i] - target_from_source * source[i]).squaredNorm();
  return cost;
}

// The alignment is the least-squares optimum: no small perturbation (scale fixed to 1 without with_scale)
// lowers the cost, and the cost's gradient along every direction vanishes.
void ExpectLeastSquaresOptimum(const Sim3d& result, const std::vector<Eigen::Vector3d>& source,
                               const std::vector<Eigen::Vector3d>& target, bool with_scale) {
  const double cost = Cost(result, source, target);
  const int dof = with_scale ? 7 : 6;
  for (int k = 0; k < dof; ++k) {
    for (double step : {1e-4, -1e-4}) {
      Eigen::Matrix<double, 7, 1> delta = Eigen::Matrix<double, 7, 1>::Zero();
      delta(k) = step;
      const double perturbed = Cost(Sim3d::Exp(delta) * result, source, target);
      EXPECT_GE(perturbed, cost - 1e-12 * (1.0 + cost)) << "direction " << k << " step " << step;
    }
    // Central-difference directional derivative relative to the curvature scale of the cost.
    Eigen::Matrix<double, 7, 1> delta = Eigen::Matrix<double, 7, 1>::Zero();
    delta(k) = 1e-6;
    const double derivative = (Cost(Sim3d::Exp(delta) * result, source, target) -
                               Cost(Sim3d::Exp(-delta) * result, source, target)) /
                              2e-6;
    EXPECT_NEAR(derivative, 0.0, 1e-6 * (1.0 + cost)) << "direction " << k;
  }
}

TEST(UmeyamaAlignmentTest, RecoversKnownSim3FromExactPoints) {
  std::mt19937 rng(1);
  const Sim3d truth(So3d::Exp(Eigen::Vector3d(0.4, -1.2, 2.0)), Eigen::Vector3d(3.0, -2.0, 10.0), 2.7);
  const auto source = RandomPoints(40, &rng);
  const auto target = Transform(truth, source);
  const auto result = UmeyamaAlignment(source, target, /*with_scale=*/true);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_LT(MaxAbsDiff(result->Matrix(), truth.Matrix()), 1e-9);
  EXPECT_NEAR(result->scale(), 2.7, 1e-12);
}

TEST(UmeyamaAlignmentTest, RecoversKnownSe3WithoutScale) {
  std::mt19937 rng(2);
  const Sim3d truth(So3d::Exp(Eigen::Vector3d(-2.5, 0.3, 0.7)), Eigen::Vector3d(-1.0, 0.5, 4.0), 1.0);
  const auto source = RandomPoints(10, &rng);
  const auto target = Transform(truth, source);
  const auto result = UmeyamaAlignment(source, target, /*with_scale=*/false);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_LT(MaxAbsDiff(result->Matrix(), truth.Matrix()), 1e-9);
  EXPECT_EQ(result->scale(), 1.0);
}

TEST(UmeyamaAlignmentTest, KeepsScaleOneWithoutScaleEvenWhenTheTargetIsScaled) {
  std::mt19937 rng(3);
  const Sim3d truth(So3d::Exp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1.0, 2.0, 3.0), 3.0);
  const auto source = RandomPoints(30, &rng);
  const auto target = Transform(truth, source);
  const auto rigid = UmeyamaAlignment(source, target, /*with_scale=*/false);
  ASSERT_TRUE(rigid.ok()) << rigid.status();
  EXPECT_EQ(rigid->scale(), 1.0);
  // The scale does not change the optimal rotation, and t = mean_y - R mean_x.
  EXPECT_LT(MaxAbsDiff(rigid->rotation().Matrix(), truth.rotation().Matrix()), 1e-9);
  ExpectLeastSquaresOptimum(*rigid, source, target, /*with_scale=*/false);
}

TEST(UmeyamaAlignmentTest, ReturnsTheLeastSquaresOptimumForNoisyPoints) {
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 0.05);
  const Sim3d truth(So3d::Exp(Eigen::Vector3d(1.0, 0.5, -0.3)), Eigen::Vector3d(0.2, -0.3, 1.5), 0.4);
  const auto source = RandomPoints(200, &rng);
  auto target = Transform(truth, source);
  for (Eigen::Vector3d& p : target) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  for (bool with_scale : {true, false}) {
    const auto result = UmeyamaAlignment(source, target, with_scale);
    ASSERT_TRUE(result.ok()) << result.status();
    ExpectLeastSquaresOptimum(*result, source, target, with_scale);
    if (with_scale) EXPECT_LT(MaxAbsDiff(result->Matrix(), truth.Matrix()), 0.05);
  }
}

TEST(UmeyamaAlignmentTest, ReturnsAProperRotationForMirroredPoints) {
  // A mirror image is best matched by a reflection, which is not allowed: U V^T has det -1 here and the S fix
  // must flip the smallest singular direction.
  std::mt19937 rng(5);
  std::vector<Eigen::Vector3d> source;
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int i = 0; i < 50; ++i)
    source.emplace_back(3.0 * uniform(rng), 2.0 * uniform(rng), 0.5 * uniform(rng));
  std::vector<Eigen::Vector3d> target;
  for (const Eigen::Vector3d& p : source) target.emplace_back(p.x(), p.y(), -p.z());
  for (bool with_scale : {true, false}) {
    const auto result = UmeyamaAlignment(source, target, with_scale);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_NEAR(result->rotation().Matrix().determinant(), 1.0, 1e-12);
    ExpectLeastSquaresOptimum(*result, source, target, with_scale);
    // The best proper rotation keeps the wide x and y axes and gives up the thin z axis: close to the
    // identity, with a mean squared error near 4 E[z^2] = 1/3 (flipping y instead would cost about 16/3).
    EXPECT_LT(MaxAbsDiff(result->rotation().Matrix(), Eigen::Matrix3d::Identity()), 0.2);
    EXPECT_LT(Cost(*result, source, target) / source.size(), 0.5);
  }
}

TEST(UmeyamaAlignmentTest, RecoversTransformOfPlanarPoints) {
  // Rank-2 covariance: the third singular vectors have arbitrary signs, the S fix makes the result unique.
  std::mt19937 rng(6);
  std::vector<Eigen::Vector3d> source;
  std::uniform_real_distribution<double> uniform(-4.0, 4.0);
  for (int i = 0; i < 20; ++i) source.emplace_back(uniform(rng), uniform(rng), 0.0);
  const Sim3d truth(So3d::Exp(Eigen::Vector3d(0.3, 2.0, -0.4)), Eigen::Vector3d(5.0, 0.0, -1.0), 1.3);
  const auto result = UmeyamaAlignment(source, Transform(truth, source), /*with_scale=*/true);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_LT(MaxAbsDiff(result->Matrix(), truth.Matrix()), 1e-9);
}

TEST(UmeyamaAlignmentTest, FailsWhenSizesDiffer) {
  std::mt19937 rng(7);
  const auto result = UmeyamaAlignment(RandomPoints(5, &rng), RandomPoints(4, &rng), true);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("5 source points but 4 target points"), std::string::npos);
}

TEST(UmeyamaAlignmentTest, FailsWithFewerThanThreePoints) {
  std::mt19937 rng(8);
  const auto points = RandomPoints(2, &rng);
  EXPECT_EQ(UmeyamaAlignment(points, points, true).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(UmeyamaAlignment({}, {}, false).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(UmeyamaAlignmentTest, FailsOnNonFiniteInput) {
  std::mt19937 rng(9);
  auto source = RandomPoints(10, &rng);
  auto target = source;
  target[3].y() = std::numeric_limits<double>::quiet_NaN();
  auto result = UmeyamaAlignment(source, target, true);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("point pair 3"), std::string::npos);
  source[0].x() = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(UmeyamaAlignment(source, source, false).ok());
}

TEST(UmeyamaAlignmentTest, FailsOnDegeneratePoints) {
  const std::vector<Eigen::Vector3d> identical(5, Eigen::Vector3d(1.0, 2.0, 3.0));
  std::mt19937 rng(10);
  const auto spread = RandomPoints(5, &rng);
  EXPECT_EQ(UmeyamaAlignment(identical, identical, true).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(UmeyamaAlignment(spread, identical, true).ok());
  EXPECT_FALSE(UmeyamaAlignment(identical, spread, false).ok());
  std::vector<Eigen::Vector3d> collinear;
  for (int i = 0; i < 10; ++i)
    collinear.push_back(Eigen::Vector3d(1.0, -2.0, 0.5) * (0.3 * i) + Eigen::Vector3d(1, 1, 1));
  const auto result = UmeyamaAlignment(collinear, collinear, true);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("degenerate"), std::string::npos);
}

}  // namespace
}  // namespace hislam
