#include "common/datasets/replica_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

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

constexpr int kWidth = 40;
constexpr int kHeight = 24;

Se3d ReplicaPose(int i) {
  Eigen::Matrix<double, 6, 1> xi;
  xi << 0.1 * i, 1.0 - 0.05 * i, -0.3, 0.2 + 0.1 * i, -0.4, 0.05 * i;
  return Se3d::Exp(xi);
}

std::string TrajLine(const Se3d& pose) {
  const Eigen::Matrix4d m = pose.Matrix();
  std::string line;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) absl::StrAppendFormat(&line, "%s%.17g", line.empty() ? "" : " ", m(r, c));
  }
  return line + "\n";
}

// Writes `n` frames as results/frame%06d.jpg + results/depth%06d.png (depth in metres through WriteDepthPng
// at 6553.5 units/m) and traj.txt.
void WriteSyntheticReplica(const std::string& folder, int n) {
  std::string traj;
  for (int i = 0; i < n; ++i) {
    ASSERT_TRUE(testing::WriteRgbAt(absl::StrFormat("%s/results/frame%06d.jpg", folder, i),
                                    PatternImage(kWidth, kHeight, i))
                    .ok());
    DepthImage depth(kWidth, kHeight);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x)
        depth.at(x, y) = static_cast<float>(PatternDepthUnits(x, y, i) / 6553.5);
    }
    depth.at(0, 0) = 0.0f;  // an invalid pixel stays invalid
    ASSERT_TRUE(
        testing::WriteDepthPngAt(absl::StrFormat("%s/results/depth%06d.png", folder, i), depth, 6553.5).ok());
    traj += TrajLine(ReplicaPose(i));
  }
  WriteText(folder + "/traj.txt", traj);
}

TEST(ReplicaReaderTest, RoundTripsImagesDepthPosesAndDefaults) {
  TempDir dir("room0");
  WriteSyntheticReplica(dir.path(), 4);
  auto reader = OpenReplicaDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 4);
  const CameraCalibration& calibration = (*reader)->calibration();
  EXPECT_EQ(calibration.width, kWidth);  // from the first image
  EXPECT_EQ(calibration.height, kHeight);
  EXPECT_EQ(calibration.intrinsics.fx, 600.0);  // the renders' camera
  EXPECT_EQ(calibration.intrinsics.fy, 600.0);
  EXPECT_EQ(calibration.intrinsics.cx, 599.5);
  EXPECT_EQ(calibration.intrinsics.cy, 339.5);
  EXPECT_THAT((*reader)->Describe(), HasSubstr("Replica"));
  const int64_t kExpectedNs[] = {0, 33333333, 66666667, 100000000};
  for (int i = 0; i < 4; ++i) {
    auto next = (*reader)->Next();
    ASSERT_TRUE(next.ok()) << next.status();
    ASSERT_TRUE(next->has_value());
    const Frame& frame = **next;
    EXPECT_EQ(frame.index, i);
    EXPECT_EQ(frame.timestamp_ns, kExpectedNs[i]);  // index / 30 fps, rounded to the nanosecond
    EXPECT_LT(MeanAbsoluteDifference(frame.rgb, PatternImage(kWidth, kHeight, i)), 3.0);
    ASSERT_TRUE(frame.depth.has_value());
    EXPECT_EQ(frame.depth->at(0, 0), 0.0f);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = (y == 0 ? 1 : 0); x < kWidth; ++x) {
        ASSERT_EQ(frame.depth->at(x, y), static_cast<float>(PatternDepthUnits(x, y, i) / 6553.5))
            << x << "," << y;
      }
    }
    ASSERT_TRUE(frame.world_from_camera.has_value());
    EXPECT_LT((frame.world_from_camera->Matrix() - ReplicaPose(i).Matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
  auto end = (*reader)->Next();
  ASSERT_TRUE(end.ok());
  EXPECT_FALSE(end->has_value());
}

TEST(ReplicaReaderTest, UsesCalibTxtAndGroundTruthTimestamps) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 3);
  WriteText(dir / "calib.txt", "30 31 19.5 11.5 0.01 -0.02 0.001 0.002 0.003\n");
  Trajectory stamped;
  for (int i = 0; i < 3; ++i) stamped.push_back({1000000000LL + 123456789LL * i, ReplicaPose(i)});
  ASSERT_TRUE(WriteTumTrajectory(dir / "groundtruth.txt", stamped).ok());
  DatasetOptions options;
  options.stride = 2;
  auto reader = OpenReplicaDataset(dir.path(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->calibration().intrinsics.fy, 31.0);
  EXPECT_EQ((*reader)->calibration().distortion.k3, 0.003);
  EXPECT_EQ((*reader)->NumFrames(), 2);
  auto first = (*reader)->Next();
  auto second = (*reader)->Next();
  ASSERT_TRUE(first.ok() && first->has_value());
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_EQ((*first)->timestamp_ns, 1000000000LL);
  EXPECT_EQ((*second)->index, 2);
  EXPECT_EQ((*second)->timestamp_ns, 1000000000LL + 2 * 123456789LL);
}

TEST(ReplicaReaderTest, FpsOptionSetsTimestampsAndGroundTruthTxtGivesPosesWithoutTraj) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 2);
  DatasetOptions options;
  options.fps = 20.0;
  options.load_depth = false;
  auto reader = OpenReplicaDataset(dir.path(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  (void)(*reader)->Next();
  auto second = (*reader)->Next();
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_EQ((*second)->timestamp_ns, 50000000LL);
  EXPECT_FALSE((*second)->depth.has_value());

  std::filesystem::remove(dir / "traj.txt");
  Trajectory stamped = {{5, ReplicaPose(7)}, {10, ReplicaPose(8)}};
  ASSERT_TRUE(WriteTumTrajectory(dir / "groundtruth.txt", stamped).ok());
  auto from_tum = OpenReplicaDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(from_tum.ok()) << from_tum.status();
  auto frame = (*from_tum)->Next();
  ASSERT_TRUE(frame.ok() && frame->has_value());
  ASSERT_TRUE((*frame)->world_from_camera.has_value());
  EXPECT_LT(((*frame)->world_from_camera->Matrix() - ReplicaPose(7).Matrix()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(ReplicaReaderTest, BadTrajectoriesNameTheLine) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 3);
  const std::string good = TrajLine(ReplicaPose(0));

  WriteText(dir / "traj.txt", good + good + "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0\n");
  auto short_line = OpenReplicaDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(short_line.ok());
  EXPECT_THAT(std::string(short_line.status().message()), HasSubstr("traj.txt:3: expected 16 numbers"));

  WriteText(dir / "traj.txt", good + "2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1\n" + good);
  EXPECT_THAT(std::string(OpenReplicaDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("traj.txt:2: pose's 3x3 block is not a rotation"));

  WriteText(dir / "traj.txt", good + "1 0 0 nan 0 1 0 0 0 0 1 0 0 0 0 1\n" + good);
  EXPECT_THAT(std::string(OpenReplicaDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("traj.txt:2: pose has non-finite"));

  WriteText(dir / "traj.txt", good + good);
  EXPECT_THAT(std::string(OpenReplicaDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("has 2 poses but"));

  DatasetOptions no_gt;
  no_gt.load_ground_truth = false;
  EXPECT_TRUE(OpenReplicaDataset(dir.path(), no_gt).ok());
}

TEST(ReplicaReaderTest, MissingFramesAndFolders) {
  TempDir dir;
  EXPECT_EQ(OpenReplicaDataset(dir / "absent", DatasetOptions()).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(OpenReplicaDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("results"));
  WriteSyntheticReplica(dir.path(), 3);
  std::filesystem::remove(dir / "results/frame000001.jpg");
  EXPECT_THAT(std::string(OpenReplicaDataset(dir.path(), DatasetOptions()).status().message()),
              HasSubstr("frame 1 is missing"));
}

TEST(ReplicaReaderTest, MissingDepthIsAnErrorWhenOthersExist) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 3);
  std::filesystem::remove(dir / "results/depth000002.png");
  const auto reader = OpenReplicaDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(reader.ok());
  EXPECT_THAT(std::string(reader.status().message()), HasSubstr("depth000002.png"));
}

TEST(ReplicaReaderTest, CorruptJpegAndSizeChangeFailTheirFrames) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 4);
  // A JPEG cut short after its header.
  auto bytes = ReadFileBytes(dir / "results/frame000001.jpg");
  ASSERT_TRUE(bytes.ok());
  bytes->resize(bytes->size() / 3);
  ASSERT_TRUE(WriteFileBytes(dir / "results/frame000001.jpg", *bytes).ok());
  ASSERT_TRUE(
      testing::WriteRgbAt(dir / "results/frame000002.jpg", PatternImage(kWidth + 8, kHeight, 2)).ok());
  WriteText(dir / "results/frame000003.jpg", "this is not a jpeg");

  auto reader = OpenReplicaDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  ASSERT_TRUE((*reader)->Next().ok());
  const auto truncated = (*reader)->Next();
  ASSERT_FALSE(truncated.ok());
  EXPECT_THAT(std::string(truncated.status().message()), HasSubstr("frame000001.jpg"));
  const auto resized = (*reader)->Next();
  ASSERT_FALSE(resized.ok());
  EXPECT_THAT(std::string(resized.status().message()),
              HasSubstr("frame000002.jpg: image is 48x24 but the sequence"));
  const auto garbage = (*reader)->Next();
  ASSERT_FALSE(garbage.ok());
  EXPECT_THAT(std::string(garbage.status().message()), HasSubstr("frame000003.jpg"));
}

TEST(ReplicaReaderTest, FactoryDetectsLayout) {
  TempDir dir;
  WriteSyntheticReplica(dir.path(), 2);
  auto format = DetectDatasetFormat(dir.path());
  ASSERT_TRUE(format.ok()) << format.status();
  EXPECT_EQ(*format, "replica");
  auto reader = CreateDatasetReader("auto", dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 2);
}

}  // namespace
}  // namespace hislam
