#include "common/datasets/folder_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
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
using ::hislam::testing::PatternImage;
using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

TEST(ImageFolderReaderTest, TimestampsFromDecimalNamesInTimeOrder) {
  TempDir dir;
  // Written out of order and with fraction lengths that sort differently by name than by time.
  const std::vector<std::string> stamps = {"1341847981.5", "1341847980.722988", "1341847981.05"};
  for (size_t i = 0; i < stamps.size(); ++i) {
    ASSERT_TRUE(
        testing::WriteRgbAt(dir / (stamps[i] + ".png"), PatternImage(20, 10, static_cast<int>(i))).ok());
  }
  WriteText(dir / "calib.txt", "100 101 9.5 4.5\n");
  auto reader = OpenImageFolderDataset(dir.path(), DatasetOptions());
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 3);
  EXPECT_EQ((*reader)->calibration().intrinsics.fy, 101.0);
  EXPECT_EQ((*reader)->calibration().width, 20);
  const int64_t expected_ns[] = {1341847980722988000LL, 1341847981050000000LL, 1341847981500000000LL};
  const int expected_seed[] = {1, 2, 0};
  for (int i = 0; i < 3; ++i) {
    auto frame = (*reader)->Next();
    ASSERT_TRUE(frame.ok() && frame->has_value()) << frame.status();
    EXPECT_EQ((*frame)->index, i);
    EXPECT_EQ((*frame)->timestamp_ns, expected_ns[i]);
    EXPECT_LT(MeanAbsoluteDifference((*frame)->rgb, PatternImage(20, 10, expected_seed[i])), 1e-9);
    EXPECT_FALSE((*frame)->depth.has_value());
    EXPECT_FALSE((*frame)->world_from_camera.has_value());
  }
}

TEST(ImageFolderReaderTest, IntegerNamesSortNumericallyOtherNamesByName) {
  TempDir numbered;
  for (const int n : {10, 9, 2}) {
    ASSERT_TRUE(testing::WriteRgbAt(numbered / absl::StrCat("rgb/", n, ".jpg"), PatternImage(16, 8, n)).ok());
  }
  WriteText(numbered / "calib.txt", "100 100 7.5 3.5\n");
  DatasetOptions options;
  options.fps = 10.0;
  auto reader = OpenImageFolderDataset(numbered.path(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  std::vector<int64_t> times;
  while (true) {
    auto frame = (*reader)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status();
    if (!frame->has_value()) break;
    times.push_back((*frame)->timestamp_ns);
  }
  EXPECT_EQ(times, (std::vector<int64_t>{200000000, 900000000, 1000000000}));  // N / 10 fps

  TempDir named;
  for (const char* name : {"b.png", "a.png", "c.jpeg"}) {
    ASSERT_TRUE(testing::WriteRgbAt(named / absl::StrCat("image/", name), PatternImage(16, 8, name[0])).ok());
  }
  WriteText(named / "image/calib.txt", "100 100 7.5 3.5\n");  // next to the images works too
  auto by_name = OpenImageFolderDataset(named.path(), DatasetOptions());
  ASSERT_TRUE(by_name.ok()) << by_name.status();
  std::vector<std::string> sources;
  std::vector<int64_t> name_times;
  while (true) {
    auto frame = (*by_name)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status();
    if (!frame->has_value()) break;
    sources.push_back((*frame)->source.substr((*frame)->source.rfind('/') + 1));
    name_times.push_back((*frame)->timestamp_ns);
  }
  EXPECT_EQ(sources, (std::vector<std::string>{"a.png", "b.png", "c.jpeg"}));
  EXPECT_EQ(name_times, (std::vector<int64_t>{0, 33333333, 66666667}));
}

TEST(ImageFolderReaderTest, MissingCalibrationAndEmptyFolders) {
  TempDir dir;
  ASSERT_TRUE(testing::WriteRgbAt(dir / "0.png", PatternImage(8, 8, 0)).ok());
  const auto no_calib = OpenImageFolderDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(no_calib.ok());
  EXPECT_THAT(std::string(no_calib.status().message()), HasSubstr("calib.txt"));

  WriteText(dir / "calib.txt", "100 100 abc 3.5\n");
  const auto bad_calib = OpenImageFolderDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(bad_calib.ok());
  EXPECT_THAT(std::string(bad_calib.status().message()), HasSubstr("calib.txt:1:"));

  TempDir empty;
  EXPECT_EQ(OpenImageFolderDataset(empty.path(), DatasetOptions()).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(OpenImageFolderDataset(empty / "absent", DatasetOptions()).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ImageFolderReaderTest, DepthSubfolderIsMatchedByStem) {
  TempDir dir;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(testing::WriteRgbAt(dir / absl::StrFormat("image/%05d.png", i), PatternImage(8, 6, i)).ok());
    Gray16Image depth{8, 6, std::vector<uint16_t>(48, static_cast<uint16_t>(1500 + i))};
    ASSERT_TRUE(testing::WriteGray16PngAt(dir / absl::StrFormat("depth/%05d.png", i), depth).ok());
  }
  WriteText(dir / "calib.txt", "50 50 3.5 2.5\n");
  DatasetOptions options;
  options.depth_units_per_meter = 5000.0;
  auto reader = OpenImageFolderDataset(dir.path(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  (void)(*reader)->Next();
  auto second = (*reader)->Next();
  ASSERT_TRUE(second.ok() && second->has_value());
  ASSERT_TRUE((*second)->depth.has_value());
  EXPECT_EQ((*second)->depth->at(3, 3), static_cast<float>(1501 / 5000.0));

  std::filesystem::remove(dir / "depth/00001.png");
  const auto missing = OpenImageFolderDataset(dir.path(), DatasetOptions());
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("depth/00001.png"));
}

// 211 Augmented ICL-NUIM frames: image/NNNNN.jpg, depth/NNNNN.png at 1000 units/m, no calib.txt.
TEST(ImageFolderReaderTest, ReadsRealIclNuimFolder) {
  const std::string folder = std::string(HISLAM_SHARED_DATA_DIR) + "/icl_aug_livingroom1_clean_211";
  if (!std::filesystem::exists(folder + "/image")) GTEST_SKIP() << "shared data absent: " << folder;
  auto format = DetectDatasetFormat(folder);
  ASSERT_TRUE(format.ok()) << format.status();
  EXPECT_EQ(*format, "folder");
  EXPECT_FALSE(CreateDatasetReader("folder", folder, DatasetOptions()).ok()) << "no calib.txt there";

  TempDir dir;
  WriteText(dir / "calib.txt", "525 525 319.5 239.5\n");
  DatasetOptions options;
  options.calibration_path = dir / "calib.txt";
  options.stride = 50;
  auto reader = CreateDatasetReader("auto", folder, options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->NumFrames(), 5);  // 0, 50, 100, 150, 200 of 211
  const CameraCalibration& calibration = (*reader)->calibration();
  EXPECT_EQ(calibration.width, 640);
  EXPECT_EQ(calibration.height, 480);
  EXPECT_EQ(calibration.intrinsics.fx, 525.0);
  EXPECT_EQ(calibration.intrinsics.cx, 319.5);
  int count = 0;
  while (true) {
    auto next = (*reader)->Next();
    ASSERT_TRUE(next.ok()) << next.status();
    if (!next->has_value()) break;
    const Frame& frame = **next;
    EXPECT_EQ(frame.index, 50 * count);
    EXPECT_EQ(frame.timestamp_ns, (50LL * count * 1000000000LL + 15) / 30);
    EXPECT_THAT(frame.source, HasSubstr(absl::StrFormat("image/%05d.jpg", 50 * count)));
    ASSERT_TRUE(frame.depth.has_value());
    // Depth equals the PNG's millimetres exactly, and looks like the room (PROVENANCE: median 1.5-1.8 m,
    // 95-98 % valid).
    auto raw = ReadGray16Png(absl::StrFormat("%s/depth/%05d.png", folder, 50 * count));
    ASSERT_TRUE(raw.ok()) << raw.status();
    std::vector<float> valid;
    for (size_t i = 0; i < raw->pixels.size(); ++i) {
      ASSERT_EQ(frame.depth->meters[i], static_cast<float>(raw->pixels[i] / 1000.0));
      if (frame.depth->meters[i] > 0.0f) valid.push_back(frame.depth->meters[i]);
    }
    EXPECT_GT(valid.size(), 0.9 * raw->pixels.size());
    std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
    EXPECT_GT(valid[valid.size() / 2], 0.5f);
    EXPECT_LT(valid[valid.size() / 2], 4.0f);
    ++count;
  }
  EXPECT_EQ(count, 5);

  DatasetOptions all;
  all.calibration_path = dir / "calib.txt";
  all.load_depth = false;
  auto full = CreateDatasetReader("folder", folder, all);
  ASSERT_TRUE(full.ok()) << full.status();
  EXPECT_EQ((*full)->NumFrames(), 211);
}

}  // namespace
}  // namespace hislam
