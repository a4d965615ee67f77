#include "common/priors/ground_truth_priors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hislam {
namespace {

// A fronto-parallel wall 2 m away with a 1 m deep hole (a depth edge) in its middle columns.
DepthImage WallWithStep(int width, int height) {
  DepthImage depth(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) depth.at(x, y) = (x >= width / 2 && x < width / 2 + 4) ? 3.0f : 2.0f;
  }
  depth.at(0, 0) = 0.0f;  // no ground truth
  return depth;
}

TEST(GroundTruthPriorsTest, DistortsInverseDepthByTheGivenScaleOffsetAndNoise) {
  const DepthImage depth = WallWithStep(40, 30);
  std::mt19937_64 rng(3);
  PriorDistortion distortion;
  distortion.scale = 1.7;
  distortion.offset = 0.05;
  distortion.noise = 0.1;
  distortion.field = SmoothField::Random(&rng, depth.width, depth.height);
  const MonocularPriors priors = DistortedDepthPrior(depth, distortion);
  ASSERT_TRUE(priors.Validate().ok());
  EXPECT_FALSE(priors.has_normals());
  EXPECT_EQ(priors.inverse_depth[0], 0.0f);  // invalid ground truth stays without a prior
  double field_min = 1.0, field_max = -1.0;
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      if (x == 0 && y == 0) continue;
      const double field = distortion.field.At(x, y);
      field_min = std::min(field_min, field), field_max = std::max(field_max, field);
      const double expected = (1.0 / depth.at(x, y) - 0.05) / 1.7 * (1.0 + 0.1 * field);
      EXPECT_NEAR(priors.inverse_depth[y * depth.width + x], expected, 1e-6);
    }
  }
  // The field is bounded and not flat (it is a ripple, not a constant factor).
  EXPECT_GE(field_min, -1.0);
  EXPECT_LE(field_max, 1.0);
  EXPECT_GT(field_max - field_min, 0.05);
  // Without noise the prior is exact up to scale and offset.
  distortion.noise = 0.0;
  const MonocularPriors exact = DistortedDepthPrior(depth, distortion);
  EXPECT_NEAR(exact.inverse_depth[5 * depth.width + 3], (0.5 - 0.05) / 1.7, 1e-6);
}

TEST(GroundTruthPriorsTest, NormalsFaceTheCameraAndVanishAcrossDepthEdges) {
  const DepthImage depth = WallWithStep(40, 30);
  PinholeIntrinsics intrinsics;
  intrinsics.fx = intrinsics.fy = 40.0;
  intrinsics.cx = 19.5;
  intrinsics.cy = 14.5;
  std::vector<float> normals = NormalsFromDepth(depth, intrinsics);
  ASSERT_EQ(normals.size(), 40u * 30u * 3u);
  auto normal = [&](int x, int y) { return &normals[(static_cast<size_t>(y) * 40 + x) * 3]; };
  // On the wall: (0, 0, -1), towards the camera.
  EXPECT_NEAR(normal(5, 10)[2], -1.0f, 1e-5);
  EXPECT_NEAR(normal(5, 10)[0], 0.0f, 1e-5);
  // Next to the step (x = 19 | 20) and on the image border: no normal.
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(normal(19, 10)[c], 0.0f);
    EXPECT_EQ(normal(20, 10)[c], 0.0f);
    EXPECT_EQ(normal(0, 10)[c], 0.0f);
  }
  // A smooth turn of at most 10 degrees per axis keeps unit length and zero vectors.
  std::mt19937_64 rng(8);
  const SmoothField turn_x = SmoothField::Random(&rng, 40, 30), turn_y = SmoothField::Random(&rng, 40, 30);
  PerturbNormals(&normals, 40, 30, 10.0, turn_x, turn_y);
  EXPECT_EQ(normal(19, 10)[2], 0.0f);
  double largest_turn = 0.0;
  for (int y = 1; y < 29; ++y) {
    for (int x = 1; x < 39; ++x) {
      const float* n = normal(x, y);
      if (n[2] == 0.0f) continue;
      EXPECT_NEAR(std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1.0, 1e-5);
      largest_turn =
          std::max(largest_turn, std::acos(std::min(1.0, static_cast<double>(-n[2]))) * 180.0 / M_PI);
    }
  }
  EXPECT_GT(largest_turn, 0.5);
  EXPECT_LE(largest_turn, std::sqrt(2.0) * 10.0 + 1e-3);
}

}  // namespace
}  // namespace hislam
