#include "common/camera/pinhole_camera.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "tests/camera/test_cameras.h"

namespace hislam {
namespace {

using ::testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Validate() of `calibration` fails with InvalidArgument and a message containing `field`.
void ExpectInvalid(const CameraCalibration& calibration, const std::string& field) {
  const absl::Status status = calibration.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
  EXPECT_THAT(std::string(status.message()), HasSubstr(field));
}

TEST(CameraCalibrationTest, ValidateAcceptsRealCalibrations) {
  EXPECT_TRUE(testing::TumFr1Calibration().Validate().ok());
  EXPECT_TRUE(testing::ReplicaCalibration().Validate().ok());
}

TEST(CameraCalibrationTest, ValidateRejectsBadSizeNamingTheField) {
  CameraCalibration c = testing::TumFr1Calibration();
  c.width = 0;
  ExpectInvalid(c, "width");
  c = testing::TumFr1Calibration();
  c.height = -3;
  ExpectInvalid(c, "height");
  EXPECT_FALSE(CameraCalibration().Validate().ok());  // default-constructed: nothing set
}

TEST(CameraCalibrationTest, ValidateRejectsBadFocalLengthsNamingTheField) {
  for (double bad : {0.0, -517.3, kNaN, kInf}) {
    CameraCalibration c = testing::TumFr1Calibration();
    c.intrinsics.fx = bad;
    ExpectInvalid(c, "fx");
    c = testing::TumFr1Calibration();
    c.intrinsics.fy = bad;
    ExpectInvalid(c, "fy");
  }
}

TEST(CameraCalibrationTest, ValidateRejectsNonFinitePrincipalPointAndDistortion) {
  for (double bad : {kNaN, kInf, -kInf}) {
    CameraCalibration c = testing::TumFr1Calibration();
    c.intrinsics.cx = bad;
    ExpectInvalid(c, "cx");
    c = testing::TumFr1Calibration();
    c.intrinsics.cy = bad;
    ExpectInvalid(c, "cy");
    c = testing::TumFr1Calibration();
    c.distortion.k3 = bad;
    ExpectInvalid(c, "k3");
    c = testing::TumFr1Calibration();
    c.distortion.p1 = bad;
    ExpectInvalid(c, "p1");
  }
  // A principal point outside the image is unusual but legal (e.g. after an off-centre crop).
  CameraCalibration c = testing::TumFr1Calibration();
  c.intrinsics.cx = -10.0;
  EXPECT_TRUE(c.Validate().ok());
}

TEST(PinholeCameraTest, BackProjectUsesInverseDepth) {
  const PinholeIntrinsics k = testing::TumFr1Calibration().intrinsics;
  const Eigen::Vector3d point = BackProject(Eigen::Vector2d(418.6, 155.3), 0.5, k);
  EXPECT_NEAR(point.x(), 100.0 / 517.3 * 2.0, 1e-15);
  EXPECT_NEAR(point.y(), -100.0 / 516.5 * 2.0, 1e-15);
  EXPECT_DOUBLE_EQ(point.z(), 2.0);
}

TEST(PinholeCameraTest, ProjectAndBackProjectRoundTrip) {
  const PinholeIntrinsics k = testing::ReplicaCalibration().intrinsics;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.5, 1199.5), v(-0.5, 679.5), inverse_depth(0.05, 5.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d pixel(u(rng), v(rng));
    const double d = inverse_depth(rng);
    const Eigen::Vector3d point = BackProject(pixel, d, k);
    EXPECT_NEAR(point.z(), 1.0 / d, 1e-12);
    Eigen::Vector2d projected;
    ASSERT_TRUE(Project(point, k, &projected));
    EXPECT_NEAR((projected - pixel).norm(), 0.0, 1e-9);
  }
}

TEST(PinholeCameraTest, ProjectRejectsPointsNotInFront) {
  const PinholeIntrinsics k = testing::ReplicaCalibration().intrinsics;
  Eigen::Vector2d pixel(-1.0, -1.0);
  EXPECT_FALSE(Project(Eigen::Vector3d(0.1, 0.2, 0.0), k, &pixel));
  EXPECT_FALSE(Project(Eigen::Vector3d(0.1, 0.2, -1.0), k, &pixel));
  EXPECT_FALSE(Project(Eigen::Vector3d(0.1, 0.2, kNaN), k, &pixel));
  EXPECT_FALSE(Project(Eigen::Vector3d(0.1, 0.2, 0.5), k, &pixel, /*min_depth=*/0.5));
  EXPECT_EQ(pixel, Eigen::Vector2d(-1.0, -1.0));  // untouched
  EXPECT_TRUE(Project(Eigen::Vector3d(0.1, 0.2, 0.6), k, &pixel, /*min_depth=*/0.5));
  EXPECT_NEAR(pixel.x(), 600.0 / 6.0 + 599.5, 1e-12);
}

TEST(PinholeCameraTest, ScaleIntrinsicsKeepsImageEdgesFixed) {
  const PinholeIntrinsics k = testing::TumFr1Calibration().intrinsics;
  // The left edge (u = -0.5) and right edge (u = 639.5) of a 640-wide image must map to the edges of the
  // 80-wide image at 1/8 scale: -0.5 and 79.5. Same for a point on the principal ray.
  const PinholeIntrinsics eighth = ScaleIntrinsics(k, 1.0 / 8.0, 1.0 / 8.0);
  EXPECT_DOUBLE_EQ(eighth.fx, 517.3 / 8.0);
  EXPECT_DOUBLE_EQ(eighth.fy, 516.5 / 8.0);
  EXPECT_DOUBLE_EQ(eighth.cx, (318.6 + 0.5) / 8.0 - 0.5);
  EXPECT_DOUBLE_EQ(eighth.cy, (255.3 + 0.5) / 8.0 - 0.5);
  for (double u : {-0.5, 639.5, 100.25}) {
    const Eigen::Vector3d ray = BackProject(Eigen::Vector2d(u, 10.0), 1.0, k);
    Eigen::Vector2d scaled;
    ASSERT_TRUE(Project(ray, eighth, &scaled));
    EXPECT_NEAR(scaled.x(), (u + 0.5) / 8.0 - 0.5, 1e-12);
  }
  const PinholeIntrinsics cropped = CropIntrinsics(k, 3.0, 5.0);
  EXPECT_DOUBLE_EQ(cropped.cx, 315.6);
  EXPECT_DOUBLE_EQ(cropped.cy, 250.3);
  EXPECT_DOUBLE_EQ(cropped.fx, k.fx);
}

TEST(CalibrationLineTest, ParsesFourEightAndNineNumbers) {
  absl::StatusOr<CalibrationLine> four = ParseCalibrationLine("535.4 539.2 320.1 247.6");
  ASSERT_TRUE(four.ok()) << four.status();
  EXPECT_DOUBLE_EQ(four->intrinsics.fx, 535.4);
  EXPECT_DOUBLE_EQ(four->intrinsics.fy, 539.2);
  EXPECT_DOUBLE_EQ(four->intrinsics.cx, 320.1);
  EXPECT_DOUBLE_EQ(four->intrinsics.cy, 247.6);
  EXPECT_TRUE(four->distortion.IsZero());

  absl::StatusOr<CalibrationLine> eight =
      ParseCalibrationLine("  517.3\t516.5 318.6 255.3 0.2624 -0.9531 -0.0054 0.0026\n");
  ASSERT_TRUE(eight.ok()) << eight.status();
  EXPECT_DOUBLE_EQ(eight->distortion.k1, 0.2624);
  EXPECT_DOUBLE_EQ(eight->distortion.k2, -0.9531);
  EXPECT_DOUBLE_EQ(eight->distortion.p1, -0.0054);
  EXPECT_DOUBLE_EQ(eight->distortion.p2, 0.0026);
  EXPECT_DOUBLE_EQ(eight->distortion.k3, 0.0);

  absl::StatusOr<CalibrationLine> nine =
      ParseCalibrationLine("517.3,516.5,318.6,255.3,0.2624,-0.9531,-0.0054,0.0026,1.1633");
  ASSERT_TRUE(nine.ok()) << nine.status();
  EXPECT_DOUBLE_EQ(nine->distortion.k3, 1.1633);
  EXPECT_DOUBLE_EQ(nine->intrinsics.cy, 255.3);

  absl::StatusOr<CameraCalibration> calibration = nine->WithImageSize(640, 480);
  ASSERT_TRUE(calibration.ok()) << calibration.status();
  EXPECT_EQ(calibration->width, 640);
  EXPECT_EQ(calibration->height, 480);
  EXPECT_DOUBLE_EQ(calibration->distortion.k3, 1.1633);
  EXPECT_FALSE(nine->WithImageSize(0, 480).ok());
}

TEST(CalibrationLineTest, RejectsOtherCounts) {
  for (const char* line : {"", "   ", "500", "500 500 320", "500 500 320 240 0.1",
                           "500 500 320 240 0.1 0.2 0.3", "500 500 320 240 0.1 0.2 0.3 0.4 0.5 0.6"}) {
    const absl::StatusOr<CalibrationLine> parsed = ParseCalibrationLine(line);
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << "'" << line << "'";
    EXPECT_THAT(std::string(parsed.status().message()), HasSubstr("expected 4, 8 or 9 numbers"));
  }
}

TEST(CalibrationLineTest, RejectsNonNumbersAndNonFiniteValues) {
  for (const auto& [line, token] :
       std::vector<std::pair<std::string, std::string>>{{"500 500 abc 240", "abc"},
                                                        {"500 500 320 240x", "240x"},
                                                        {"nan 500 320 240", "nan"},
                                                        {"500 inf 320 240", "inf"},
                                                        {"500 500 320 240 0.1 0.2 0.3 NaN", "NaN"},
                                                        {"500 500 320 240 0.1 0.2 0.3 0.4 1e999", "1e999"}}) {
    const absl::StatusOr<CalibrationLine> parsed = ParseCalibrationLine(line);
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << line;
    EXPECT_THAT(std::string(parsed.status().message()), HasSubstr("'" + token + "'")) << line;
  }
  EXPECT_FALSE(ParseCalibrationLine("-500 500 320 240").ok());
  EXPECT_FALSE(ParseCalibrationLine("500 0 320 240").ok());
}

}  // namespace
}  // namespace hislam
