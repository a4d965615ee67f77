#include "common/datasets/scannet_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/datasets/dataset_factory.h"
#include "common/io/image_codec.h"
#include "dataset_test_util.h"

namespace hislam {
namespace {

using ::hislam::testing::MeanAbsoluteDifference;
using ::hislam::testing::PatternDepthUnits;
using ::hislam::testing::PatternImage;
using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

constexpr int kColorWidth = 32;
constexpr int kColorHeight = 24;
constexpr int kDepthWidth = 16;  // half the colour resolution, as ScanNet's 640x480 depth vs 1296x968 colour
constexpr int kDepthHeight = 12;
constexpr int kInvalidPoseFrame = 4;

Se3d ScanNetPose(int i) {
  Eigen::Matrix<double, 6, 1> xi;
  xi << 2.0 + 0.1 * i, 3.0, 1.5 - 0.02 * i, -1.9, 0.1 * i, 0.3;
  return Se3d::Exp(xi);
}

// Rows of four numbers with `decimals` digits after the point, as ScanNet's exporter writes them.
std::string MatrixText(const Eigen::Matrix4d& m, int decimals = 9) {
  std::string text;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) absl::StrAppendFormat(&text, "%s%.*f", c > 0 ? " " : "", decimals, m(r, c));
    text += "\n";
  }
  return text;
}

// 12 frames 0..11 (so that numeric order differs from name order), depth at half resolution, frame 4 with an
// invalid (-inf) pose as ScanNet writes for lost tracking.
void WriteSyntheticScanNet(const std::string& folder, int n = 12) {
  for (int i = 0; i < n; ++i) {
    ASSERT_TRUE(testing::WriteRgbAt(absl::StrCat(folder, "/color/", i, ".jpg"),
                                    PatternImage(kColorWidth, kColorHeight, i))
                    .ok());
    Gray16Image depth{kDepthWidth, kDepthHeight, std::vector<uint16_t>(kDepthWidth * kDepthHeight)};
    for (int y = 0; y < kDepthHeight; ++y) {
      for (int x = 0; x < kDepthWidth; ++x) depth.pixels[y * kDepthWidth + x] = PatternDepthUnits(x, y, i);
    }
    ASSERT_TRUE(testing::WriteGray16PngAt(absl::StrCat(folder, "/depth/", i, ".png"), depth).ok());
    if (i == kInvalidPoseFrame) {
      WriteText(absl::StrCat(folder, "/pose/", i, ".txt"),
                "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n");
    } else {
      WriteText(absl::StrCat(folder, "/pose/", i, ".txt"), MatrixText(ScanNetPose(i).Matrix()));
    }
  }
  WriteText(folder + "/intrinsic/intrinsic_color.txt",
            "1169.621094 0.000000 646.295044 0.000000\n0.000000 1167.105103 489.927032 0.000000\n"
            "0.000000 0.000000 1.000000 0.000000\n0.000000 0.000000 0.000000 1.000000\n");
}

TEST(ScanNetReaderTest, SortsNumericallyResizesDepthAndSkipsInvalidPoses) {
  TempDir dir("scene0000_00");
  WriteSyntheticScanNet(dir.path());
  auto reader = OpenScanNetDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 12);
  const CameraCalibration& calibration = (*reader)->calibration();
  EXPECT_EQ(calibration.width, kColorWidth);
  EXPECT_EQ(calibration.height, kColorHeight);
  EXPECT_EQ(calibration.intrinsics.fx, 1169.621094);
  EXPECT_EQ(calibration.intrinsics.fy, 1167.105103);
  EXPECT_EQ(calibration.intrinsics.cx, 646.295044);
  EXPECT_EQ(calibration.intrinsics.cy, 489.927032);
  for (int i = 0; i < 12; ++i) {
    auto next = (*reader)->Next();
    ASSERT_TRUE(next.ok()) << next.status();
    ASSERT_TRUE(next->has_value());
    const Frame& frame = **next;
    EXPECT_EQ(frame.index, i);
    EXPECT_THAT(frame.source, HasSubstr(absl::StrCat("color/", i, ".jpg")));
    EXPECT_EQ(frame.timestamp_ns, (i * 1000000000LL + 15) / 30);  // i / 30 fps, rounded
    EXPECT_LT(MeanAbsoluteDifference(frame.rgb, PatternImage(kColorWidth, kColorHeight, i)), 3.0);
    ASSERT_TRUE(frame.depth.has_value());
    ASSERT_EQ(frame.depth->width, kColorWidth);
    ASSERT_EQ(frame.depth->height, kColorHeight);
    for (int y = 0; y < kColorHeight; ++y) {
      for (int x = 0; x < kColorWidth; ++x) {
        // Nearest neighbour at exactly half resolution: colour pixel (x, y) reads depth pixel (x / 2, y / 2).
        ASSERT_EQ(frame.depth->at(x, y), static_cast<float>(PatternDepthUnits(x / 2, y / 2, i) / 1000.0));
      }
    }
    if (i == kInvalidPoseFrame) {
      EXPECT_FALSE(frame.world_from_camera.has_value());
    } else {
      ASSERT_TRUE(frame.world_from_camera.has_value()) << i;
      EXPECT_LT((frame.world_from_camera->Matrix() - ScanNetPose(i).Matrix()).cwiseAbs().maxCoeff(), 1e-8);
    }
  }
  auto end = (*reader)->Next();
  ASSERT_TRUE(end.ok());
  EXPECT_FALSE(end->has_value());
}

TEST(ScanNetReaderTest, SixDecimalPosesAreAccepted) {
  TempDir dir;
  WriteSyntheticScanNet(dir.path(), 2);
  WriteText(dir / "pose/1.txt", MatrixText(ScanNetPose(1).Matrix(), 6));
  auto reader = OpenScanNetDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  (void)(*reader)->Next();
  auto second = (*reader)->Next();
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_LT(((*second)->world_from_camera->Matrix() - ScanNetPose(1).Matrix()).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(ScanNetReaderTest, ErrorsNameTheFile) {
  TempDir dir;
  WriteSyntheticScanNet(dir.path(), 3);
  WriteText(dir / "pose/2.txt", "1 0 0 0\n0 1 0 0\n0 0 3 0\n0 0 0 1\n");
  auto bad_pose = OpenScanNetDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(bad_pose.ok());
  EXPECT_THAT(std::string(bad_pose.status().message()),
              HasSubstr("pose/2.txt: pose's 3x3 block is not a rotation"));

  std::filesystem::remove(dir / "pose/2.txt");
  EXPECT_THAT(std::string(OpenScanNetDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("pose/2.txt"));
  DatasetOptions no_gt;
  no_gt.load_ground_truth = false;
  EXPECT_TRUE(OpenScanNetDataset(dir.path(), no_gt).ok());

  std::filesystem::remove(dir / "depth/1.png");
  EXPECT_THAT(std::string(OpenScanNetDataset(dir.path(), no_gt).status().message()),
              HasSubstr("depth/1.png"));
  no_gt.load_depth = false;
  EXPECT_TRUE(OpenScanNetDataset(dir.path(), no_gt).ok());

  std::filesystem::remove(dir / "intrinsic/intrinsic_color.txt");
  const auto no_intrinsics = OpenScanNetDataset(dir.path(), no_gt);
  EXPECT_EQ(no_intrinsics.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(no_intrinsics.status().message()), HasSubstr("intrinsic_color.txt"));
  WriteText(dir / "calib.txt", "500 500 16 12\n");
  no_gt.calibration_path = dir / "calib.txt";
  auto with_override = OpenScanNetDataset(dir.path(), no_gt);
  ASSERT_TRUE(with_override.ok()) << with_override.status();
  EXPECT_EQ((*with_override)->calibration().intrinsics.fx, 500.0);
}

TEST(ScanNetReaderTest, FactoryDetectsLayout) {
  TempDir dir;
  WriteSyntheticScanNet(dir.path(), 2);
  auto format = DetectDatasetFormat(dir.path());
  ASSERT_TRUE(format.ok()) << format.status();
  EXPECT_EQ(*format, "scannet");
}

}  // namespace
}  // namespace hislam
