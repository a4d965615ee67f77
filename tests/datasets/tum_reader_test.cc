#include "common/datasets/tum_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/datasets/dataset_factory.h"
#include "common/io/image_codec.h"
#include "common/io/trajectory_io.h"
#include "dataset_test_util.h"

namespace hislam {
namespace {

using ::hislam::testing::MeanAbsoluteDifference;
using ::hislam::testing::PatternDepthUnits;
using ::hislam::testing::PatternImage;
using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

constexpr int kWidth = 32;
constexpr int kHeight = 24;
constexpr int64_t kStartNs = 1305031102175304000;  // a TUM-like epoch time, 1305031102.175304 s

Se3d PoseAt(double t) {
  Eigen::Matrix<double, 6, 1> xi;
  xi << 0.5 * t, -0.2 * t, 1.0 + 0.1 * t, 0.3 * t, 0.1, -0.2 * t;
  return Se3d::Exp(xi);
}

// A TUM sequence of `n` rgb frames 0.1 s apart; depth 4 ms after each rgb frame except frame 2 (50 ms after,
// beyond the default 20 ms gap); ground truth at 100 Hz, offset by 3 ms, from 0.05 s after the first frame
// (so frame 0 has none within 20 ms).
struct SyntheticTum {
  std::vector<int64_t> rgb_ns;
  std::vector<int64_t> depth_ns;
  Trajectory ground_truth;
};

SyntheticTum WriteSyntheticTum(const std::string& folder, int n) {
  SyntheticTum tum;
  std::string rgb_list = "# color images\n# timestamp filename\n";
  std::string depth_list = "# depth maps\n";
  for (int i = 0; i < n; ++i) {
    const int64_t t = kStartNs + i * 100000000LL;
    tum.rgb_ns.push_back(t);
    const std::string stamp = FormatNanosecondsAsSeconds(t);
    const std::string rgb_name = absl::StrCat("rgb/", stamp, ".png");
    EXPECT_TRUE(
        testing::WriteRgbAt(absl::StrCat(folder, "/", rgb_name), PatternImage(kWidth, kHeight, i)).ok());
    absl::StrAppend(&rgb_list, stamp, " ", rgb_name, "\n");

    const int64_t td = t + (i == 2 ? 50000000LL : 4000000LL);
    tum.depth_ns.push_back(td);
    const std::string depth_stamp = FormatNanosecondsAsSeconds(td);
    const std::string depth_name = absl::StrCat("depth/", depth_stamp, ".png");
    Gray16Image depth{kWidth, kHeight, std::vector<uint16_t>(kWidth * kHeight)};
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) depth.pixels[y * kWidth + x] = PatternDepthUnits(x, y, i);
    }
    EXPECT_TRUE(testing::WriteGray16PngAt(absl::StrCat(folder, "/", depth_name), depth).ok());
    absl::StrAppend(&depth_list, depth_stamp, " ", depth_name, "\n");
  }
  for (int64_t t = kStartNs + 53000000LL; t < kStartNs + n * 100000000LL; t += 10000000LL) {
    tum.ground_truth.push_back({t, PoseAt((t - kStartNs) * 1e-9)});
  }
  WriteText(folder + "/rgb.txt", rgb_list);
  WriteText(folder + "/depth.txt", depth_list);
  EXPECT_TRUE(WriteTumTrajectory(folder + "/groundtruth.txt", tum.ground_truth).ok());
  return tum;
}

std::vector<Frame> ReadAll(DatasetReader& reader) {
  std::vector<Frame> frames;
  while (true) {
    auto frame = reader.Next();
    EXPECT_TRUE(frame.ok()) << frame.status();
    if (!frame.ok() || !frame->has_value()) break;
    frames.push_back(std::move(**frame));
  }
  return frames;
}

TEST(TumReaderTest, NamesCameraFromFolderName) {
  const auto fr1 = TumCalibrationFromName("rgbd_dataset_freiburg1_desk");
  ASSERT_TRUE(fr1.has_value());
  EXPECT_EQ(fr1->intrinsics.fx, 517.3);
  EXPECT_EQ(fr1->intrinsics.cy, 255.3);
  EXPECT_EQ(fr1->distortion.k1, 0.2624);
  EXPECT_EQ(fr1->distortion.k3, 1.1633);
  const auto fr2 = TumCalibrationFromName("rgbd_dataset_freiburg2_xyz");
  ASSERT_TRUE(fr2.has_value());
  EXPECT_EQ(fr2->intrinsics.fx, 520.9);
  EXPECT_TRUE(fr2->distortion.IsZero());
  const auto fr3 = TumCalibrationFromName("tum_fr3_long_office_17");
  ASSERT_TRUE(fr3.has_value());
  EXPECT_EQ(fr3->intrinsics.fy, 539.2);
  EXPECT_TRUE(TumCalibrationFromName("FR3").has_value());
  EXPECT_FALSE(TumCalibrationFromName("frame_data").has_value());
  EXPECT_FALSE(TumCalibrationFromName("fr12_scene").has_value());
  EXPECT_FALSE(TumCalibrationFromName("afr1").has_value());
  EXPECT_FALSE(TumCalibrationFromName("freiburg4").has_value());
  EXPECT_FALSE(TumCalibrationFromName("sequence").has_value());
}

TEST(TumReaderTest, AssociatesNearestDepthAndPoseWithinGap) {
  TempDir dir("rgbd_dataset_freiburg1_synthetic");
  const SyntheticTum tum = WriteSyntheticTum(dir.path(), 6);
  auto reader = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 6);
  const CameraCalibration& calibration = (*reader)->calibration();
  EXPECT_EQ(calibration.width, kWidth);
  EXPECT_EQ(calibration.height, kHeight);
  EXPECT_EQ(calibration.intrinsics.fx, 517.3);  // freiburg1 from the folder name
  EXPECT_EQ(calibration.distortion.k2, -0.9531);

  auto written_gt = ReadTumTrajectory(dir / "groundtruth.txt");
  ASSERT_TRUE(written_gt.ok());
  const std::vector<Frame> frames = ReadAll(**reader);
  ASSERT_EQ(frames.size(), 6u);
  for (int i = 0; i < 6; ++i) {
    const Frame& frame = frames[i];
    EXPECT_EQ(frame.index, i);
    EXPECT_EQ(frame.timestamp_ns, tum.rgb_ns[i]);
    EXPECT_LT(MeanAbsoluteDifference(frame.rgb, PatternImage(kWidth, kHeight, i)), 1e-9);  // PNG: lossless
    EXPECT_THAT(frame.source, HasSubstr(FormatNanosecondsAsSeconds(tum.rgb_ns[i])));
    if (i == 2) {
      EXPECT_FALSE(frame.depth.has_value()) << "depth 50 ms away must not be associated";
    } else {
      ASSERT_TRUE(frame.depth.has_value()) << i;
      for (int y = 0; y < kHeight; y += 5) {
        for (int x = 0; x < kWidth; x += 3) {
          EXPECT_EQ(frame.depth->at(x, y), static_cast<float>(PatternDepthUnits(x, y, i) / 5000.0));
        }
      }
    }
    if (i == 0) {
      EXPECT_FALSE(frame.world_from_camera.has_value()) << "nearest ground truth is 53 ms away";
      continue;
    }
    ASSERT_TRUE(frame.world_from_camera.has_value()) << i;
    // GT samples sit at 3 ms past each 10 ms step: the nearest to t is t + 3 ms.
    const int64_t expected_t = tum.rgb_ns[i] + 3000000LL;
    const StampedPose* expected = nullptr;
    for (const StampedPose& p : *written_gt) {
      if (p.timestamp_ns == expected_t) expected = &p;
    }
    ASSERT_NE(expected, nullptr);
    EXPECT_LT(
        (frame.world_from_camera->Matrix() - expected->world_from_camera.Matrix()).cwiseAbs().maxCoeff(),
        1e-12);
  }
}

TEST(TumReaderTest, StrideLimitAndWiderGap) {
  TempDir dir("rgbd_dataset_freiburg3_synthetic");
  const SyntheticTum tum = WriteSyntheticTum(dir.path(), 7);
  DatasetOptions options;
  options.stride = 2;
  options.max_frames = 3;
  options.max_association_dt_s = 0.06;
  options.load_depth = false;
  auto reader = OpenTumDataset(dir.path(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->calibration().intrinsics.fx, 535.4);
  EXPECT_EQ((*reader)->NumFrames(), 3);
  const std::vector<Frame> frames = ReadAll(**reader);
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0].index, 0);
  EXPECT_EQ(frames[1].index, 2);
  EXPECT_EQ(frames[2].index, 4);
  EXPECT_EQ(frames[2].timestamp_ns, tum.rgb_ns[4]);
  for (const Frame& frame : frames) EXPECT_FALSE(frame.depth.has_value());
  EXPECT_TRUE(frames[0].world_from_camera.has_value()) << "53 ms is within a 60 ms gap";
}

TEST(TumReaderTest, CalibrationOverrideAndCalibFileBeatFolderName) {
  TempDir dir("rgbd_dataset_freiburg1_synthetic");
  WriteSyntheticTum(dir.path(), 2);
  WriteText(dir / "calib.txt", "400 410 15.5 11.5\n");
  auto from_file = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(from_file.ok()) << from_file.status();
  EXPECT_EQ((*from_file)->calibration().intrinsics.fy, 410.0);
  EXPECT_TRUE((*from_file)->calibration().distortion.IsZero());

  WriteText(dir / "other_calib.txt", "300 301 16 12 0.1 0.01 0.001 0.002\n");
  DatasetOptions options;
  options.calibration_path = dir / "other_calib.txt";
  auto overridden = OpenTumDataset(dir.path(), options);
  ASSERT_TRUE(overridden.ok()) << overridden.status();
  EXPECT_EQ((*overridden)->calibration().intrinsics.fx, 300.0);
  EXPECT_EQ((*overridden)->calibration().distortion.p2, 0.002);
}

TEST(TumReaderTest, UnknownCameraAsksForCalibration) {
  TempDir dir("some_sequence");
  WriteSyntheticTum(dir.path(), 2);
  auto reader = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(reader.ok());
  EXPECT_THAT(std::string(reader.status().message()), HasSubstr("--calib"));
}

TEST(TumReaderTest, ErrorsNameFileAndLine) {
  TempDir dir("rgbd_dataset_freiburg2_bad");
  WriteSyntheticTum(dir.path(), 3);
  WriteText(dir / "rgb.txt", "# header\n1305031102.175304 rgb/a.png\n1305031102.275304\n");
  auto truncated = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(truncated.ok());
  EXPECT_THAT(std::string(truncated.status().message()),
              HasSubstr("rgb.txt:3: expected 'timestamp filename'"));

  WriteText(dir / "rgb.txt", "1305031102.17x rgb/a.png\n");
  EXPECT_THAT(std::string(OpenTumDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("rgb.txt:1: bad timestamp"));

  WriteText(dir / "rgb.txt", "1305031102.5 rgb/a.png\n1305031102.4 rgb/b.png\n");
  EXPECT_THAT(std::string(OpenTumDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("rgb.txt:2: timestamp 1305031102.4 is not after"));

  WriteText(dir / "rgb.txt", "1305031102.5 rgb/missing.png\n");
  const auto missing = OpenTumDataset(dir.path(), DatasetOptions());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("rgb.txt:1: image"));

  const auto no_folder = OpenTumDataset(dir / "nonexistent", DatasetOptions());
  EXPECT_EQ(no_folder.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(no_folder.status().message()), HasSubstr("nonexistent"));
}

TEST(TumReaderTest, BadGroundTruthLineFailsOpen) {
  TempDir dir("rgbd_dataset_freiburg2_badgt");
  WriteSyntheticTum(dir.path(), 2);
  WriteText(dir / "groundtruth.txt", "# gt\n1305031102.175304 1 2 3 0 0 0 1\n1305031102.185304 1 2 3 0 0\n");
  const auto reader = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(reader.ok());
  EXPECT_THAT(std::string(reader.status().message()), HasSubstr("groundtruth.txt:3"));
}

TEST(TumReaderTest, CorruptImageFailsThatFrameOnly) {
  TempDir dir("rgbd_dataset_freiburg2_corrupt");
  const SyntheticTum tum = WriteSyntheticTum(dir.path(), 3);
  const std::string victim = dir / absl::StrCat("rgb/", FormatNanosecondsAsSeconds(tum.rgb_ns[1]), ".png");
  WriteText(victim, "\x89PNG\r\n\x1a\n garbage");
  auto reader = OpenTumDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  ASSERT_TRUE((*reader)->Next().ok());
  const auto bad = (*reader)->Next();
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr(victim));
  const auto after = (*reader)->Next();
  ASSERT_TRUE(after.ok()) << after.status();
  ASSERT_TRUE(after->has_value());
  EXPECT_EQ((*after)->index, 2);
  const auto end = (*reader)->Next();
  ASSERT_TRUE(end.ok());
  EXPECT_FALSE(end->has_value());
}

// The real 17-frame TUM fr3/long_office_household subset (no depth; full mocap ground truth).
TEST(TumReaderTest, ReadsRealFr3Subset) {
  const std::string folder = std::string(HISLAM_SHARED_DATA_DIR) + "/tum_fr3_long_office_17";
  if (!std::filesystem::exists(folder + "/rgb.txt")) GTEST_SKIP() << "shared data absent: " << folder;
  auto format = DetectDatasetFormat(folder);
  ASSERT_TRUE(format.ok()) << format.status();
  EXPECT_EQ(*format, "tum");
  auto reader = CreateDatasetReader("auto", folder, DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 17);
  const CameraCalibration& calibration = (*reader)->calibration();
  EXPECT_EQ(calibration.width, 640);
  EXPECT_EQ(calibration.height, 480);
  EXPECT_EQ(calibration.intrinsics.fx, 535.4);  // "fr3" in the folder name
  EXPECT_EQ(calibration.intrinsics.cx, 320.1);

  auto interpolated = ReadTumTrajectory(folder + "/groundtruth_at_frames.txt");
  ASSERT_TRUE(interpolated.ok()) << interpolated.status();
  ASSERT_EQ(interpolated->size(), 17u);
  const std::vector<Frame> frames = ReadAll(**reader);
  ASSERT_EQ(frames.size(), 17u);
  EXPECT_EQ(frames[0].timestamp_ns, 1341847980722988000LL);
  EXPECT_EQ(frames[16].timestamp_ns, 1341847996874766000LL);
  for (int i = 0; i < 17; ++i) {
    const Frame& frame = frames[i];
    EXPECT_EQ(frame.rgb.width, 640);
    EXPECT_FALSE(frame.depth.has_value());
    EXPECT_EQ(frame.timestamp_ns, (*interpolated)[i].timestamp_ns);
    if (i == 0) {
      // PROVENANCE.md: the first frame is 0.067 s before the first mocap sample, beyond the 0.02 s gap.
      EXPECT_FALSE(frame.world_from_camera.has_value());
      continue;
    }
    ASSERT_TRUE(frame.world_from_camera.has_value()) << i;
    // Nearest sample (<= 6 ms away at <= 1 m/s) vs the interpolated pose at the frame time.
    const Se3d& expected = (*interpolated)[i].world_from_camera;
    EXPECT_LT((frame.world_from_camera->translation() - expected.translation()).norm(), 0.01) << i;
    EXPECT_LT((expected.rotation().Inverse() * frame.world_from_camera->rotation()).Log().norm(), 0.01) << i;
  }
  // Within 0.1 s the first frame gets the first mocap sample.
  DatasetOptions wide;
  wide.max_association_dt_s = 0.1;
  wide.max_frames = 1;
  auto wide_reader = CreateDatasetReader("tum", folder, wide);
  ASSERT_TRUE(wide_reader.ok()) << wide_reader.status();
  auto first = (*wide_reader)->Next();
  ASSERT_TRUE(first.ok() && first->has_value());
  ASSERT_TRUE((*first)->world_from_camera.has_value());
  EXPECT_NEAR((*first)->world_from_camera->translation().x(), -0.6832, 1e-9);
}

}  // namespace
}  // namespace hislam
