// Only compiled when hislam_datasets is built with OpenCV.
#include "common/datasets/video_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "common/datasets/dataset_factory.h"
#include "dataset_test_util.h"

namespace hislam {
namespace {

using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

constexpr int kWidth = 64;
constexpr int kHeight = 48;
constexpr int kFrames = 10;
constexpr double kFps = 10.0;

// Frame i is a flat colour with BGR = (200, 20 * i, 10): blue dominant, so a missing BGR -> RGB swap shows.
cv::Vec3b FrameColorBgr(int i) { return cv::Vec3b(200, static_cast<uchar>(20 * i), 10); }

bool WriteTestVideo(const std::string& path) {
  cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), kFps, cv::Size(kWidth, kHeight));
  if (!writer.isOpened()) return false;
  for (int i = 0; i < kFrames; ++i)
    writer.write(cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(FrameColorBgr(i))));
  writer.release();
  return true;
}

TEST(VideoReaderTest, ReadsMjpegAviWithTimestampsAndRgbOrder) {
  TempDir dir;
  const std::string video = dir / "clip.avi";
  if (!WriteTestVideo(video)) GTEST_SKIP() << "OpenCV has no MJPG writer here";
  WriteText(dir / "calib.txt", "50 50 31.5 23.5\n");
  auto reader = CreateDatasetReader("auto", video, DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), kFrames);
  EXPECT_EQ((*reader)->calibration().width, kWidth);
  EXPECT_EQ((*reader)->calibration().height, kHeight);
  EXPECT_EQ((*reader)->calibration().intrinsics.cx, 31.5);
  EXPECT_THAT((*reader)->Describe(), HasSubstr("clip.avi"));
  int count = 0;
  while (true) {
    auto next = (*reader)->Next();
    ASSERT_TRUE(next.ok()) << next.status();
    if (!next->has_value()) break;
    const Frame& frame = **next;
    EXPECT_EQ(frame.index, count);
    EXPECT_NEAR(static_cast<double>(frame.timestamp_ns), count * 1e9 / kFps, 1e6) << count;  // within 1 ms
    EXPECT_FALSE(frame.depth.has_value());
    const uint8_t* p = frame.rgb.at(kWidth / 2, kHeight / 2);
    const cv::Vec3b bgr = FrameColorBgr(count);
    EXPECT_NEAR(p[0], bgr[2], 6);  // R
    EXPECT_NEAR(p[1], bgr[1], 6);  // G
    EXPECT_NEAR(p[2], bgr[0], 6);  // B
    ++count;
  }
  EXPECT_EQ(count, kFrames);
}

TEST(VideoReaderTest, StrideAndLimit) {
  TempDir dir;
  const std::string video = dir / "clip.avi";
  if (!WriteTestVideo(video)) GTEST_SKIP() << "OpenCV has no MJPG writer here";
  WriteText(dir / "cam.txt", "50 50 31.5 23.5\n");
  DatasetOptions options;
  options.calibration_path = dir / "cam.txt";
  options.stride = 3;
  auto reader = OpenVideoDataset(video, options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 4);
  std::vector<int64_t> indices;
  while (true) {
    auto next = (*reader)->Next();
    ASSERT_TRUE(next.ok()) << next.status();
    if (!next->has_value()) break;
    indices.push_back((*next)->index);
    EXPECT_NEAR(static_cast<double>((*next)->timestamp_ns), (*next)->index * 1e9 / kFps, 1e6);
    EXPECT_NEAR((*next)->rgb.at(0, 0)[1], FrameColorBgr(static_cast<int>((*next)->index))[1], 6);
  }
  EXPECT_EQ(indices, (std::vector<int64_t>{0, 3, 6, 9}));

  options.max_frames = 2;
  auto limited = OpenVideoDataset(video, options);
  ASSERT_TRUE(limited.ok()) << limited.status();
  EXPECT_EQ((*limited)->NumFrames(), 2);
  int count = 0;
  while (true) {
    auto next = (*limited)->Next();
    ASSERT_TRUE(next.ok());
    if (!next->has_value()) break;
    ++count;
  }
  EXPECT_EQ(count, 2);
}

TEST(VideoReaderTest, ErrorsForMissingCalibrationAndUnreadableFiles) {
  TempDir dir;
  const std::string video = dir / "clip.avi";
  if (!WriteTestVideo(video)) GTEST_SKIP() << "OpenCV has no MJPG writer here";
  const auto no_calib = OpenVideoDataset(video, DatasetOptions());
  ASSERT_FALSE(no_calib.ok());
  EXPECT_THAT(std::string(no_calib.status().message()), HasSubstr("calib.txt"));

  WriteText(dir / "calib.txt", "50 50 31.5 23.5\n");
  WriteText(dir / "junk.avi", "definitely not a video");
  const auto junk = OpenVideoDataset(dir / "junk.avi", DatasetOptions());
  ASSERT_FALSE(junk.ok());
  EXPECT_THAT(std::string(junk.status().message()), HasSubstr("junk.avi"));
  EXPECT_EQ(OpenVideoDataset(dir / "absent.avi", DatasetOptions()).status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace hislam
