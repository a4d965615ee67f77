#include "common/camera/image_resize.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "tests/camera/test_cameras.h"

namespace hislam {
namespace {

ResizeOptions CenterCrop() {
  ResizeOptions options;
  options.crop_anchor = CropAnchor::kCenter;
  return options;
}

TEST(ResizeOptionsTest, ValidateRejectsBadValues) {
  EXPECT_TRUE(ResizeOptions().Validate().ok());
  for (double area :
       {0.0, -5.0, 0.5, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    ResizeOptions options;
    options.target_area = area;
    EXPECT_FALSE(options.Validate().ok()) << area;
  }
  ResizeOptions options;
  options.multiple = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = ResizeOptions();
  options.crop_anchor = static_cast<CropAnchor>(7);
  EXPECT_FALSE(options.Validate().ok());
}

TEST(ResizeGeometryTest, VgaBecomes512By384) {
  const absl::StatusOr<ResizeGeometry> geometry = ComputeResizeGeometry(640, 480);
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  EXPECT_EQ(geometry->resized_width, 512);
  EXPECT_EQ(geometry->resized_height, 384);
  EXPECT_EQ(geometry->output_width, 512);
  EXPECT_EQ(geometry->output_height, 384);
  EXPECT_EQ(geometry->crop_x, 0);
  EXPECT_EQ(geometry->crop_y, 0);
  EXPECT_DOUBLE_EQ(geometry->ScaleX(), 0.8);
  EXPECT_DOUBLE_EQ(geometry->ScaleY(), 0.8);
}

TEST(ResizeGeometryTest, ReplicaIsResizedAndCroppedToMultiplesOfEight) {
  // s = sqrt(384 * 512 / (1200 * 680)) = 0.49086: 589.03 x 333.78 rounds to 589 x 334, cropped to 584 x 328.
  const absl::StatusOr<ResizeGeometry> top_left = ComputeResizeGeometry(1200, 680);
  ASSERT_TRUE(top_left.ok()) << top_left.status();
  EXPECT_EQ(top_left->resized_width, 589);
  EXPECT_EQ(top_left->resized_height, 334);
  EXPECT_EQ(top_left->output_width, 584);
  EXPECT_EQ(top_left->output_height, 328);
  EXPECT_EQ(top_left->crop_x, 0);
  EXPECT_EQ(top_left->crop_y, 0);
  const absl::StatusOr<ResizeGeometry> centred = ComputeResizeGeometry(1200, 680, CenterCrop());
  ASSERT_TRUE(centred.ok());
  EXPECT_EQ(centred->output_width, 584);
  EXPECT_EQ(centred->output_height, 328);
  EXPECT_EQ(centred->crop_x, 2);  // 5 columns dropped: 2 left, 3 right
  EXPECT_EQ(centred->crop_y, 3);  // 6 rows dropped: 3 top, 3 bottom
  // HI-SLAM's larger input area, and an upscale.
  ResizeOptions hislam;
  hislam.target_area = 400.0 * 536.0;
  const absl::StatusOr<ResizeGeometry> larger = ComputeResizeGeometry(640, 480, hislam);
  ASSERT_TRUE(larger.ok());
  EXPECT_EQ(larger->output_width % 8, 0);
  EXPECT_EQ(larger->output_height % 8, 0);
  const absl::StatusOr<ResizeGeometry> up = ComputeResizeGeometry(320, 240);
  ASSERT_TRUE(up.ok());
  EXPECT_EQ(up->output_width, 512);
  EXPECT_EQ(up->output_height, 384);
}

TEST(ResizeGeometryTest, RejectsBadSizes) {
  EXPECT_FALSE(ComputeResizeGeometry(0, 480).ok());
  EXPECT_FALSE(ComputeResizeGeometry(640, -1).ok());
  ResizeOptions tiny;
  tiny.target_area = 16.0;  // 4 x 4 pixels, less than one multiple of 8
  EXPECT_FALSE(ComputeResizeGeometry(640, 640, tiny).ok());
  ResizeOptions huge;
  huge.target_area = 1e12;
  EXPECT_FALSE(ComputeResizeGeometry(640, 480, huge).ok());
  ResizeOptions bad;
  bad.multiple = -8;
  EXPECT_FALSE(ComputeResizeGeometry(640, 480, bad).ok());
}

// A 3D point projects to the same place, mapped into the resized image, before and after the resize.
void ExpectPointsStayPut(const CameraCalibration& calibration, const ResizeOptions& options) {
  const absl::StatusOr<ResizeGeometry> geometry =
      ComputeResizeGeometry(calibration.width, calibration.height, options);
  ASSERT_TRUE(geometry.ok());
  const absl::StatusOr<CameraCalibration> resized = ResizeCalibration(calibration, *geometry);
  ASSERT_TRUE(resized.ok()) << resized.status();
  EXPECT_EQ(resized->width, geometry->output_width);
  EXPECT_EQ(resized->height, geometry->output_height);
  EXPECT_DOUBLE_EQ(resized->distortion.k1, calibration.distortion.k1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> xy(-2.0, 2.0), z(0.5, 6.0);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d point(xy(rng), xy(rng), z(rng));
    Eigen::Vector2d before, after;
    ASSERT_TRUE(Project(point, calibration.intrinsics, &before));
    ASSERT_TRUE(Project(point, resized->intrinsics, &after));
    const Eigen::Vector2d expected((before.x() + 0.5) * geometry->ScaleX() - 0.5 - geometry->crop_x,
                                   (before.y() + 0.5) * geometry->ScaleY() - 0.5 - geometry->crop_y);
    EXPECT_NEAR((after - expected).norm(), 0.0, 1e-9);
  }
}

TEST(ResizeIntrinsicsTest, PointsProjectToTheSamePlaceAfterResize) {
  ExpectPointsStayPut(testing::TumFr1Calibration(), ResizeOptions());
  ExpectPointsStayPut(testing::ReplicaCalibration(), ResizeOptions());
  ExpectPointsStayPut(testing::ReplicaCalibration(), CenterCrop());
  const absl::StatusOr<ResizeGeometry> geometry = ComputeResizeGeometry(1200, 680, CenterCrop());
  ASSERT_TRUE(geometry.ok());
  const PinholeIntrinsics k = ResizeIntrinsics(testing::ReplicaCalibration().intrinsics, *geometry);
  EXPECT_DOUBLE_EQ(k.fx, 600.0 * 589.0 / 1200.0);
  EXPECT_DOUBLE_EQ(k.fy, 600.0 * 334.0 / 680.0);
  EXPECT_NEAR(k.cx, 600.0 * 589.0 / 1200.0 - 0.5 - 2.0, 1e-12);
  EXPECT_NEAR(k.cy, 340.0 * 334.0 / 680.0 - 0.5 - 3.0, 1e-12);
  CameraCalibration wrong_size = testing::ReplicaCalibration();
  wrong_size.width = 1000;
  EXPECT_FALSE(ResizeCalibration(wrong_size, *geometry).ok());
}

// Renders a Gaussian blob (sigma in pixels) centred on `centre` into channel 0.
RgbImage RenderBlob(int width, int height, const Eigen::Vector2d& centre, double sigma) {
  RgbImage image(width, height);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const double r2 = (Eigen::Vector2d(u, v) - centre).squaredNorm();
      image.at(u, v)[0] = static_cast<uint8_t>(std::lround(255.0 * std::exp(-0.5 * r2 / (sigma * sigma))));
    }
  }
  return image;
}

Eigen::Vector2d Centroid(const RgbImage& image) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double mass = 0.0;
  for (int v = 0; v < image.height; ++v) {
    for (int u = 0; u < image.width; ++u) {
      const double value = image.at(u, v)[0];
      sum += value * Eigen::Vector2d(u, v);
      mass += value;
    }
  }
  return sum / mass;
}

// The resampled image content agrees with the resized intrinsics: a blob seen at a 3D point's projection ends
// up where the resized camera projects that point. A half-pixel convention error would show as
// 0.5 * |1 - s| pixels (0.1 for 640 -> 512, 0.25 for Replica, 0.5 for a 2x upscale).
void ExpectBlobFollowsIntrinsics(const CameraCalibration& calibration, const ResizeOptions& options) {
  const Eigen::Vector3d point(0.37, -0.21, 2.3);
  Eigen::Vector2d before;
  ASSERT_TRUE(Project(point, calibration.intrinsics, &before));
  const RgbImage image = RenderBlob(calibration.width, calibration.height, before, 6.0);
  const absl::StatusOr<ResizedFrame> frame = ResizeFrame(calibration, image, nullptr, options);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_TRUE(frame->depth.empty());
  Eigen::Vector2d after;
  ASSERT_TRUE(Project(point, frame->calibration.intrinsics, &after));
  EXPECT_LT((Centroid(frame->rgb) - after).norm(), 0.03)
      << "input " << calibration.width << "x" << calibration.height << " centroid "
      << Centroid(frame->rgb).transpose() << " projection " << after.transpose();
}

TEST(ResizeImageTest, ImageContentFollowsTheResizedIntrinsics) {
  ExpectBlobFollowsIntrinsics(testing::TumFr1Calibration(), ResizeOptions());
  ExpectBlobFollowsIntrinsics(testing::ReplicaCalibration(), ResizeOptions());
  ExpectBlobFollowsIntrinsics(testing::ReplicaCalibration(), CenterCrop());
  CameraCalibration small;  // upscaled 2x: bilinear path
  small.width = 320;
  small.height = 240;
  small.intrinsics = {260.0, 258.0, 160.2, 119.7};
  ExpectBlobFollowsIntrinsics(small, ResizeOptions());
}

TEST(ResizeImageTest, AreaAveragingKeepsAConstantImageConstant) {
  RgbImage image(640, 480);
  for (size_t i = 0; i < image.pixels.size(); i += 3) {
    image.pixels[i] = 37;
    image.pixels[i + 1] = 128;
    image.pixels[i + 2] = 250;
  }
  for (const auto& [width, height] : std::vector<std::pair<int, int>>{
           {512, 384}, {589, 334}, {100, 77}, {700, 300}, {640, 480}, {1280, 960}}) {
    const absl::StatusOr<RgbImage> resized = ResizeRgb(image, width, height);
    ASSERT_TRUE(resized.ok()) << resized.status();
    ASSERT_EQ(resized->width, width);
    ASSERT_EQ(resized->height, height);
    for (size_t i = 0; i < resized->pixels.size(); i += 3) {
      ASSERT_EQ(resized->pixels[i], 37) << width << "x" << height;
      ASSERT_EQ(resized->pixels[i + 1], 128);
      ASSERT_EQ(resized->pixels[i + 2], 250);
    }
  }
}

RgbImage Checkerboard(int width, int height, int cell) {
  RgbImage image(width, height);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const uint8_t value = ((u / cell + v / cell) & 1) ? 255 : 0;
      image.at(u, v)[0] = image.at(u, v)[1] = image.at(u, v)[2] = value;
    }
  }
  return image;
}

double MeanOfChannel(const RgbImage& image, int channel) {
  double sum = 0.0;
  for (size_t i = channel; i < image.pixels.size(); i += 3) sum += image.pixels[i];
  return sum / (static_cast<double>(image.width) * image.height);
}

TEST(ResizeImageTest, AreaAveragingOfACheckerboardGivesItsMean) {
  // One-pixel cells halved: every output pixel averages two black and two white pixels.
  const absl::StatusOr<RgbImage> halved = ResizeRgb(Checkerboard(640, 480, 1), 320, 240);
  ASSERT_TRUE(halved.ok());
  for (uint8_t value : halved->pixels) ASSERT_TRUE(value == 127 || value == 128) << int{value};
  // Four-pixel cells shrunk 4x: each output pixel covers exactly one cell.
  const absl::StatusOr<RgbImage> cells = ResizeRgb(Checkerboard(640, 480, 4), 160, 120);
  ASSERT_TRUE(cells.ok());
  for (int v = 0; v < 120; ++v) {
    for (int u = 0; u < 160; ++u) ASSERT_EQ(cells->at(u, v)[0], ((u + v) & 1) ? 255 : 0);
  }
  // Non-integer factor (0.8, DROID's 640 -> 512): each output pixel covers 1.25 x 1.25 input pixels, so
  // values vary, but the mean is kept and no output pixel is pure black or white.
  const absl::StatusOr<RgbImage> shrunk = ResizeRgb(Checkerboard(640, 480, 1), 512, 384);
  ASSERT_TRUE(shrunk.ok());
  EXPECT_NEAR(MeanOfChannel(*shrunk, 0), 127.5, 0.5);
  for (uint8_t value : shrunk->pixels) ASSERT_TRUE(value > 60 && value < 195) << int{value};
}

TEST(ResizeImageTest, RejectsMalformedImages) {
  EXPECT_FALSE(ResizeRgb(RgbImage(), 10, 10).ok());
  EXPECT_FALSE(ResizeRgb(RgbImage(20, 20), 0, 10).ok());
  RgbImage truncated(20, 20);
  truncated.pixels.pop_back();
  EXPECT_FALSE(ResizeRgb(truncated, 10, 10).ok());
  EXPECT_FALSE(ResizeDepth(DepthImage(), 10, 10).ok());
  const absl::StatusOr<ResizeGeometry> geometry = ComputeResizeGeometry(640, 480);
  ASSERT_TRUE(geometry.ok());
  EXPECT_FALSE(ApplyResize(RgbImage(641, 480), *geometry).ok());
  EXPECT_FALSE(ApplyResize(DepthImage(640, 481), *geometry).ok());
  const CameraCalibration calibration = testing::TumFr1Calibration();
  EXPECT_FALSE(ResizeFrame(calibration, RgbImage(320, 240)).ok());
  const DepthImage wrong_depth(320, 240);
  EXPECT_FALSE(ResizeFrame(calibration, RgbImage(640, 480), &wrong_depth).ok());
  CameraCalibration invalid = calibration;
  invalid.intrinsics.fy = -1.0;
  EXPECT_FALSE(ResizeFrame(invalid, RgbImage(640, 480)).ok());
}

DepthImage IndexDepth(int width, int height) {
  DepthImage depth(width, height);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) depth.at(u, v) = static_cast<float>(u + 10000 * v);
  }
  return depth;
}

TEST(ResizeImageTest, DepthUsesTheNearestInputPixel) {
  const DepthImage depth = IndexDepth(1200, 680);
  for (const ResizeOptions& options : {ResizeOptions(), CenterCrop()}) {
    const absl::StatusOr<ResizeGeometry> geometry = ComputeResizeGeometry(1200, 680, options);
    ASSERT_TRUE(geometry.ok());
    const absl::StatusOr<DepthImage> resized = ApplyResize(depth, *geometry);
    ASSERT_TRUE(resized.ok()) << resized.status();
    ASSERT_EQ(resized->width, 584);
    ASSERT_EQ(resized->height, 328);
    for (int v = 0; v < resized->height; ++v) {
      for (int u = 0; u < resized->width; ++u) {
        // The input pixel that contains the output pixel's centre.
        const int x = static_cast<int>(std::floor((u + geometry->crop_x + 0.5) / geometry->ScaleX()));
        const int y = static_cast<int>(std::floor((v + geometry->crop_y + 0.5) / geometry->ScaleY()));
        ASSERT_EQ(resized->at(u, v), depth.at(x, y)) << u << " " << v;
      }
    }
  }
  const absl::StatusOr<DepthImage> up = ResizeDepth(IndexDepth(3, 2), 6, 4);
  ASSERT_TRUE(up.ok());
  EXPECT_EQ(up->at(0, 0), 0.0f);
  EXPECT_EQ(up->at(1, 1), 0.0f);
  EXPECT_EQ(up->at(2, 1), 1.0f);
  EXPECT_EQ(up->at(5, 3), 2.0f + 10000.0f);
}

TEST(ResizeFrameTest, ResizesCalibrationColourAndDepthTogether) {
  const CameraCalibration calibration = testing::TumFr1Calibration();
  const RgbImage rgb = Checkerboard(640, 480, 8);
  const DepthImage depth = IndexDepth(640, 480);
  const absl::StatusOr<ResizedFrame> frame = ResizeFrame(calibration, rgb, &depth);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->rgb.width, 512);
  EXPECT_EQ(frame->rgb.height, 384);
  EXPECT_EQ(frame->depth.width, 512);
  EXPECT_EQ(frame->depth.height, 384);
  EXPECT_EQ(frame->calibration.width, 512);
  EXPECT_EQ(frame->calibration.height, 384);
  EXPECT_DOUBLE_EQ(frame->calibration.intrinsics.fx, 517.3 * 0.8);
  EXPECT_DOUBLE_EQ(frame->calibration.intrinsics.fy, 516.5 * 0.8);
  EXPECT_NEAR(frame->calibration.intrinsics.cx, 319.1 * 0.8 - 0.5, 1e-12);
  EXPECT_NEAR(frame->calibration.intrinsics.cy, 255.8 * 0.8 - 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(frame->calibration.distortion.k3, 1.1633);
  EXPECT_TRUE(frame->calibration.Validate().ok());
}

}  // namespace
}  // namespace hislam
