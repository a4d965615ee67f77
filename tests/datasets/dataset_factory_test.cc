#include "common/datasets/dataset_factory.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "common/io/image_codec.h"
#include "dataset_test_util.h"

namespace hislam {
namespace {

using ::hislam::testing::PatternImage;
using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

TEST(DatasetFactoryTest, RejectsUnknownFormatsAndBadOptions) {
  TempDir dir;
  const auto unknown = CreateDatasetReader("kitti", dir.path(), DatasetOptions());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(unknown.status().message()), HasSubstr("kitti"));
  DatasetOptions bad;
  bad.stride = 0;
  EXPECT_THAT(std::string(CreateDatasetReader("folder", dir.path(), bad).status().message()),
              HasSubstr("stride"));
}

TEST(DatasetFactoryTest, DetectsLayoutsAndReportsMissingPaths) {
  TempDir dir;
  EXPECT_EQ(DetectDatasetFormat(dir / "absent").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(CreateDatasetReader("auto", dir / "absent", DatasetOptions()).status().code(),
            absl::StatusCode::kNotFound);
  const auto nothing = DetectDatasetFormat(dir.path());
  EXPECT_EQ(nothing.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(nothing.status().message()), HasSubstr("cannot tell the dataset format"));

  ASSERT_TRUE(testing::WriteRgbAt(dir / "rgb/0.png", PatternImage(8, 8, 0)).ok());
  EXPECT_EQ(*DetectDatasetFormat(dir.path()), "folder");
  WriteText(dir / "rgb.txt", "1.0 rgb/0.png\n");
  EXPECT_EQ(*DetectDatasetFormat(dir.path()), "tum");
  WriteText(dir / "movie.mp4", "not really a video");
  EXPECT_EQ(*DetectDatasetFormat(dir / "movie.mp4"), "video");
  // Case is ignored in the format name.
  WriteText(dir / "calib.txt", "10 10 3.5 3.5\n");
  EXPECT_TRUE(CreateDatasetReader("TUM", dir.path(), DatasetOptions()).ok());
}

#ifndef HISLAM_HAVE_OPENCV
TEST(DatasetFactoryTest, VideoNeedsOpenCv) {
  TempDir dir;
  WriteText(dir / "movie.avi", "x");
  const auto reader = CreateDatasetReader("video", dir / "movie.avi", DatasetOptions());
  EXPECT_EQ(reader.status().code(), absl::StatusCode::kUnimplemented);
  EXPECT_THAT(std::string(reader.status().message()), HasSubstr("without OpenCV"));
}
#endif

}  // namespace
}  // namespace hislam
