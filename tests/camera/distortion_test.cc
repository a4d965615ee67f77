#include "common/camera/distortion.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/core/check.h"
#include "tests/camera/test_cameras.h"

namespace hislam {
namespace {

TEST(DistortionTest, ZeroDistortionIsIdentity) {
  const Eigen::Vector2d x(0.3, -0.2);
  Eigen::Matrix2d jacobian;
  EXPECT_EQ(Distort(x, RadialTangentialDistortion(), &jacobian), x);
  EXPECT_TRUE(jacobian.isIdentity(0.0));
}

TEST(DistortionTest, MatchesTheModelFormula) {
  const RadialTangentialDistortion d = testing::TumFr1Calibration().distortion;
  const double x = 0.4, y = -0.3, r2 = x * x + y * y;
  const double radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
  const Eigen::Vector2d expected(x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
                                 y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y);
  EXPECT_NEAR((Distort(Eigen::Vector2d(x, y), d) - expected).norm(), 0.0, 1e-15);
}

TEST(DistortionTest, JacobianMatchesCentralDifferences) {
  const RadialTangentialDistortion d = testing::TumFr1Calibration().distortion;
  for (const Eigen::Vector2d& x : {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(0.4, -0.3),
                                   Eigen::Vector2d(-0.6, -0.5), Eigen::Vector2d(0.1, 0.45)}) {
    Eigen::Matrix2d analytic;
    Distort(x, d, &analytic);
    Eigen::Matrix2d numeric;
    constexpr double kStep = 1e-6;
    for (int i = 0; i < 2; ++i) {
      const Eigen::Vector2d step = Eigen::Vector2d::Unit(i) * kStep;
      numeric.col(i) = (Distort(x + step, d) - Distort(x - step, d)) / (2.0 * kStep);
    }
    EXPECT_LT((analytic - numeric).cwiseAbs().maxCoeff(), 1e-8) << x.transpose();
  }
}

// Every pixel of the TUM fr1 image: Undistort converges to 1e-12 and inverts Distort.
TEST(DistortionTest, UndistortRoundTripsOverTheTumFr1Image) {
  const CameraCalibration calibration = testing::TumFr1Calibration();
  int max_iterations = 0;
  double max_round_trip = 0.0;
  for (int v = 0; v < calibration.height; ++v) {
    for (int u = 0; u < calibration.width; ++u) {
      // Distorted pixel -> undistorted normalised point.
      const Eigen::Vector2d distorted = PixelToNormalized(Eigen::Vector2d(u, v), calibration.intrinsics);
      const UndistortResult result = Undistort(distorted, calibration.distortion);
      ASSERT_TRUE(result.converged) << u << " " << v << " residual " << result.residual;
      ASSERT_LE(result.residual, 1e-12);
      ASSERT_LE((Distort(result.undistorted, calibration.distortion) - distorted).norm(), 1e-12);
      max_iterations = std::max(max_iterations, result.iterations);
      // Undistorted point -> Distort -> Undistort comes back to it.
      const Eigen::Vector2d again =
          Undistort(Distort(result.undistorted, calibration.distortion), calibration.distortion).undistorted;
      max_round_trip = std::max(max_round_trip, (again - result.undistorted).norm());
    }
  }
  EXPECT_LE(max_iterations, 8);
  EXPECT_LT(max_round_trip, 1e-11);
  // The corner moves by several pixels: the test exercises real distortion, not a near-identity.
  const absl::StatusOr<Eigen::Vector2d> corner = UndistortPixel(Eigen::Vector2d(0.0, 0.0), calibration);
  ASSERT_TRUE(corner.ok()) << corner.status();
  EXPECT_GT(corner->norm(), 5.0);
}

TEST(DistortionTest, UndistortReportsFailureToConverge) {
  const RadialTangentialDistortion d = testing::TumFr1Calibration().distortion;
  UndistortOptions one_step;
  one_step.max_iterations = 1;
  const UndistortResult capped = Undistort(Eigen::Vector2d(-0.6, -0.5), d, one_step);
  EXPECT_FALSE(capped.converged);
  EXPECT_EQ(capped.iterations, 1);
  EXPECT_GT(capped.residual, 1e-12);

  // Barrel distortion k1 = -0.5 maps radius r to r (1 - r^2 / 2), at most 0.544 (at r = sqrt(2/3)): a
  // distorted point at radius 0.6 has no preimage.
  RadialTangentialDistortion barrel;
  barrel.k1 = -0.5;
  EXPECT_NEAR(MonotonicDistortionRadius(barrel), std::sqrt(2.0 / 3.0), 1e-12);
  const UndistortResult impossible = Undistort(Eigen::Vector2d(0.6, 0.0), barrel);
  EXPECT_FALSE(impossible.converged);
  EXPECT_TRUE(std::isfinite(impossible.residual));
  const UndistortResult possible = Undistort(Eigen::Vector2d(0.5, 0.0), barrel);
  EXPECT_TRUE(possible.converged);
  EXPECT_NEAR(possible.undistorted.x() * (1.0 - 0.5 * possible.undistorted.x() * possible.undistorted.x()),
              0.5, 1e-12);

  CameraCalibration calibration;
  calibration.width = 100;
  calibration.height = 100;
  calibration.intrinsics = {100.0, 100.0, 50.0, 50.0};
  calibration.distortion = barrel;
  EXPECT_EQ(UndistortPixel(Eigen::Vector2d(110.0, 50.0), calibration).status().code(),
            absl::StatusCode::kOutOfRange);
}

TEST(DistortionTest, MonotonicRadiusIsUnboundedForTumFr1) {
  EXPECT_EQ(MonotonicDistortionRadius(testing::TumFr1Calibration().distortion), kMaxSearchedDistortionRadius);
  EXPECT_EQ(MonotonicDistortionRadius(RadialTangentialDistortion()), kMaxSearchedDistortionRadius);
}

TEST(DistortionTest, OptionsAndMapInputsAreValidated) {
  UndistortOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.max_iterations = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = UndistortOptions();
  options.tolerance = -1.0;
  EXPECT_FALSE(options.Validate().ok());
  options.tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(options.Validate().ok());

  const CameraCalibration source = testing::TumFr1Calibration();
  EXPECT_FALSE(BuildUndistortionMap(source, source).ok());  // distorted output camera
  CameraCalibration bad = source;
  bad.intrinsics.fx = 0.0;
  EXPECT_FALSE(BuildUndistortionMap(bad).ok());

  const absl::StatusOr<UndistortionMap> map = BuildUndistortionMap(source);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_FALSE(RemapRgbBilinear(RgbImage(320, 240), *map).ok());
  EXPECT_FALSE(RemapDepthNearest(DepthImage(640, 479), *map).ok());
  RgbImage truncated(640, 480);
  truncated.pixels.resize(100);
  EXPECT_FALSE(RemapRgbBilinear(truncated, *map).ok());
}

// Checkerboard of 16-pixel cells, in undistorted pixel coordinates.
uint8_t Checker(const Eigen::Vector2d& pixel) {
  const int cx = static_cast<int>(std::floor((pixel.x() + 0.5) / 16.0));
  const int cy = static_cast<int>(std::floor((pixel.y() + 0.5) / 16.0));
  return ((cx + cy) & 1) ? 230 : 20;
}

// Distance from an undistorted pixel centre to the nearest cell border.
double DistanceToCellBorder(const Eigen::Vector2d& pixel) {
  auto distance = [](double coordinate) {
    const double phase = std::fmod(coordinate + 0.5, 16.0);
    return std::min(phase, 16.0 - phase);
  };
  return std::min(distance(pixel.x()), distance(pixel.y()));
}

// The image a TUM fr1 camera sees of a checkerboard whose undistorted rendering is Checker(): each distorted
// pixel shows what lies at its undistorted position.
RgbImage RenderDistortedChecker(const CameraCalibration& calibration) {
  RgbImage image(calibration.width, calibration.height);
  for (int v = 0; v < calibration.height; ++v) {
    for (int u = 0; u < calibration.width; ++u) {
      const absl::StatusOr<Eigen::Vector2d> ideal = UndistortPixel(Eigen::Vector2d(u, v), calibration);
      HISLAM_CHECK(ideal.ok());
      const uint8_t value = Checker(*ideal);
      uint8_t* p = image.at(u, v);
      p[0] = value;
      p[1] = static_cast<uint8_t>(255 - value);
      p[2] = value;
    }
  }
  return image;
}

TEST(UndistortImageTest, UndistortedCheckerboardLinesUpWithTheUndistortedRendering) {
  const CameraCalibration calibration = testing::TumFr1Calibration();
  const RgbImage distorted = RenderDistortedChecker(calibration);
  const absl::StatusOr<UndistortionMap> map = BuildUndistortionMap(calibration);
  ASSERT_TRUE(map.ok()) << map.status();
  const absl::StatusOr<RgbImage> undistorted = RemapRgbBilinear(distorted, *map);
  ASSERT_TRUE(undistorted.ok()) << undistorted.status();
  ASSERT_EQ(undistorted->width, 640);
  ASSERT_EQ(undistorted->height, 480);

  // Pixels clear of the cell borders (bilinear taps reach 1 source pixel, about 1.6 undistorted pixels at the
  // corners) must be exact; compare the same pixels without undistortion to show the check can fail.
  int checked = 0, exact = 0, exact_without_undistortion = 0, outside = 0;
  for (int v = 0; v < 480; ++v) {
    for (int u = 0; u < 640; ++u) {
      const Eigen::Vector2d pixel(u, v);
      const size_t index = static_cast<size_t>(v) * 640 + u;
      const float sx = map->source_x[index], sy = map->source_y[index];
      if (!(sx >= -0.5f && sx <= 639.5f && sy >= -0.5f && sy <= 479.5f)) {
        ++outside;
        EXPECT_EQ(undistorted->at(u, v)[0], 0);
        continue;
      }
      if (DistanceToCellBorder(pixel) < 2.5) continue;
      ++checked;
      const uint8_t expected = Checker(pixel);
      const uint8_t* got = undistorted->at(u, v);
      exact += got[0] == expected && got[1] == 255 - expected && got[2] == expected;
      exact_without_undistortion += distorted.at(u, v)[0] == expected;
    }
  }
  EXPECT_GT(checked, 150000);
  EXPECT_EQ(exact, checked);
  EXPECT_LT(exact_without_undistortion, checked * 0.9);
  // The lens sees less than a pinhole camera of the same intrinsics, so the undistorted image has empty
  // borders: about 6 (top, bottom) to 8 (left, right) pixel wide borders, wider at the corners: 5.6% of the
  // image.
  EXPECT_GT(outside, 640 * 480 / 50);
  EXPECT_LT(outside, 640 * 480 / 10);
}

TEST(UndistortImageTest, DepthRemapCopiesNearestValuesWithoutBlending) {
  const CameraCalibration calibration = testing::TumFr1Calibration();
  // Two surfaces: 1 m left of undistorted column 300, 3 m right of it.
  DepthImage distorted(calibration.width, calibration.height);
  for (int v = 0; v < calibration.height; ++v) {
    for (int u = 0; u < calibration.width; ++u) {
      const absl::StatusOr<Eigen::Vector2d> ideal = UndistortPixel(Eigen::Vector2d(u, v), calibration);
      ASSERT_TRUE(ideal.ok());
      distorted.at(u, v) = ideal->x() < 300.0 ? 1.0f : 3.0f;
    }
  }
  const absl::StatusOr<UndistortionMap> map = BuildUndistortionMap(calibration);
  ASSERT_TRUE(map.ok());
  const absl::StatusOr<DepthImage> undistorted = RemapDepthNearest(distorted, *map);
  ASSERT_TRUE(undistorted.ok()) << undistorted.status();
  int wrong_side = 0;
  for (int v = 0; v < 480; ++v) {
    for (int u = 0; u < 640; ++u) {
      const float value = undistorted->at(u, v);
      ASSERT_TRUE(value == 0.0f || value == 1.0f || value == 3.0f) << value;  // nothing in between
      if (value == 0.0f) continue;
      // The nearest source pixel is within about one undistorted pixel of the exact position.
      if (std::abs(u - 300.0) > 1.5) wrong_side += (value == 1.0f) != (u < 300);
    }
  }
  EXPECT_EQ(wrong_side, 0);
}

TEST(UndistortImageTest, WiderOutputCameraLeavesUnseenPixelsEmpty) {
  const CameraCalibration source = testing::TumFr1Calibration();
  CameraCalibration wide;
  wide.width = 800;
  wide.height = 600;
  wide.intrinsics = {400.0, 400.0, 399.5, 299.5};
  const absl::StatusOr<UndistortionMap> map = BuildUndistortionMap(source, wide);
  ASSERT_TRUE(map.ok()) << map.status();
  RgbImage white(640, 480);
  std::fill(white.pixels.begin(), white.pixels.end(), 255);
  DepthImage ones(640, 480);
  std::fill(ones.meters.begin(), ones.meters.end(), 1.0f);
  const absl::StatusOr<RgbImage> rgb = RemapRgbBilinear(white, *map);
  const absl::StatusOr<DepthImage> depth = RemapDepthNearest(ones, *map);
  ASSERT_TRUE(rgb.ok() && depth.ok());
  EXPECT_EQ(rgb->at(0, 0)[0], 0);
  EXPECT_EQ(depth->at(0, 0), 0.0f);
  EXPECT_EQ(rgb->at(400, 300)[1], 255);
  EXPECT_EQ(depth->at(400, 300), 1.0f);
}

}  // namespace
}  // namespace hislam
