#include "common/datasets/dataset_files.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "dataset_test_util.h"

namespace hislam {
namespace {

using ::hislam::testing::TempDir;
using ::hislam::testing::WriteText;
using ::testing::HasSubstr;

TEST(DatasetOptionsTest, ValidateAcceptsDefaultsAndNamesBadFields) {
  EXPECT_TRUE(DatasetOptions().Validate().ok());
  DatasetOptions options;
  options.stride = 0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("stride"));
  options = DatasetOptions();
  options.max_frames = -2;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("max_frames"));
  options = DatasetOptions();
  options.max_association_dt_s = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("max_association_dt_s"));
  options = DatasetOptions();
  options.fps = 0.0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("fps"));
  options = DatasetOptions();
  options.depth_units_per_meter = -1.0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("depth_units_per_meter"));
}

TEST(DatasetFilesTest, SelectFramesAppliesStrideThenLimit) {
  DatasetOptions options;
  options.stride = 3;
  EXPECT_EQ(SelectFrames(10, options), (std::vector<int64_t>{0, 3, 6, 9}));
  options.max_frames = 2;
  EXPECT_EQ(SelectFrames(10, options), (std::vector<int64_t>{0, 3}));
  options.max_frames = 0;
  EXPECT_TRUE(SelectFrames(10, options).empty());
}

TEST(DatasetFilesTest, TimestampFromIndexRoundsToNanoseconds) {
  EXPECT_EQ(TimestampFromIndex(0, 30.0), 0);
  EXPECT_EQ(TimestampFromIndex(1, 30.0), 33333333);
  EXPECT_EQ(TimestampFromIndex(2, 30.0), 66666667);
  EXPECT_EQ(TimestampFromIndex(30, 30.0), 1000000000);
}

TEST(DatasetFilesTest, ParseNumberIsStrict) {
  EXPECT_DOUBLE_EQ(*ParseNumber("1.5e-3", "x"), 1.5e-3);
  EXPECT_DOUBLE_EQ(*ParseNumber("+2", "x"), 2.0);
  EXPECT_TRUE(std::isinf(*ParseNumber("-inf", "x")));
  EXPECT_FALSE(ParseNumber("1.5x", "f.txt:3").ok());
  EXPECT_FALSE(ParseNumber("", "f.txt:3").ok());
  EXPECT_THAT(std::string(ParseNumber("abc", "f.txt:3").status().message()), HasSubstr("f.txt:3: 'abc'"));
}

TEST(DatasetFilesTest, ParseFrameNumberAcceptsDigitsOnly) {
  EXPECT_EQ(ParseFrameNumber("000123"), 123);
  EXPECT_EQ(ParseFrameNumber("0"), 0);
  EXPECT_FALSE(ParseFrameNumber("12a").has_value());
  EXPECT_FALSE(ParseFrameNumber("-1").has_value());
  EXPECT_FALSE(ParseFrameNumber("1.5").has_value());
  EXPECT_FALSE(ParseFrameNumber("").has_value());
}

TEST(DatasetFilesTest, ReadDataLinesSkipsCommentsAndKeepsLineNumbers) {
  TempDir dir;
  WriteText(dir / "list.txt", "# header\n\n1 a\r\n  # indented comment\n2 b\n");
  auto lines = ReadDataLines(dir / "list.txt");
  ASSERT_TRUE(lines.ok()) << lines.status();
  ASSERT_EQ(lines->size(), 2u);
  EXPECT_EQ((*lines)[0].number, 3);
  EXPECT_EQ((*lines)[0].text, "1 a");
  EXPECT_EQ((*lines)[1].number, 5);
  const auto missing = ReadDataLines(dir / "nope.txt");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("nope.txt"));
}

TEST(DatasetFilesTest, ReadCalibrationFileNamesFileAndLine) {
  TempDir dir;
  WriteText(dir / "calib.txt", "# fx fy cx cy\n525 525 319.5 239.5\n");
  auto calib = ReadCalibrationFile(dir / "calib.txt");
  ASSERT_TRUE(calib.ok()) << calib.status();
  EXPECT_EQ(calib->intrinsics.fx, 525.0);
  EXPECT_EQ(calib->intrinsics.cy, 239.5);
  EXPECT_TRUE(calib->distortion.IsZero());

  WriteText(dir / "bad.txt", "\n525 525 319.5\n");
  auto bad = ReadCalibrationFile(dir / "bad.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("bad.txt:2:"));

  WriteText(dir / "two.txt", "525 525 319.5 239.5\n500 500 300 200\n");
  EXPECT_THAT(std::string(ReadCalibrationFile(dir / "two.txt").status().message()), HasSubstr("two.txt:2:"));
  WriteText(dir / "empty.txt", "# nothing\n");
  EXPECT_FALSE(ReadCalibrationFile(dir / "empty.txt").ok());
}

TEST(DatasetFilesTest, PoseFromMatrixAcceptsRotationsAndRejectsOthers) {
  const Se3d pose = Se3d::Exp((Eigen::Matrix<double, 6, 1>() << 0.3, -1.2, 2.0, 0.4, -0.2, 1.1).finished());
  auto parsed = PoseFromMatrix(pose.Matrix(), "m");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_LT((parsed->Matrix() - pose.Matrix()).cwiseAbs().maxCoeff(), 1e-12);

  // Six printed decimals, as ScanNet writes them, still pass and come out orthonormal.
  Eigen::Matrix4d rounded = pose.Matrix();
  for (int i = 0; i < 16; ++i) rounded.data()[i] = std::round(rounded.data()[i] * 1e6) / 1e6;
  auto from_rounded = PoseFromMatrix(rounded, "m");
  ASSERT_TRUE(from_rounded.ok()) << from_rounded.status();
  const Eigen::Matrix3d r = from_rounded->rotation().Matrix();
  EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);

  Eigen::Matrix4d scaled = pose.Matrix();
  scaled.topLeftCorner<3, 3>() *= 1.01;
  EXPECT_THAT(std::string(PoseFromMatrix(scaled, "traj.txt:7").status().message()),
              HasSubstr("traj.txt:7: pose's 3x3 block is not a rotation"));
  Eigen::Matrix4d reflected = pose.Matrix();
  reflected.col(0) *= -1.0;
  EXPECT_FALSE(PoseFromMatrix(reflected, "m").ok());
  Eigen::Matrix4d bad_row = pose.Matrix();
  bad_row(3, 0) = 0.5;
  EXPECT_FALSE(PoseFromMatrix(bad_row, "m").ok());
  Eigen::Matrix4d with_nan = pose.Matrix();
  with_nan(1, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(std::string(PoseFromMatrix(with_nan, "m").status().message()), HasSubstr("non-finite"));
}

TEST(DatasetFilesTest, ReadMatrix4FileNeedsSixteenNumbers) {
  TempDir dir;
  WriteText(dir / "m.txt", "1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n");
  auto m = ReadMatrix4File(dir / "m.txt");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ((*m)(1, 3), 2.0);
  WriteText(dir / "short.txt", "1 0 0 1\n0 1 0 2\n0 0 1 3\n");
  EXPECT_THAT(std::string(ReadMatrix4File(dir / "short.txt").status().message()), HasSubstr("16 numbers"));
  WriteText(dir / "word.txt", "1 0 0 1\n0 1 x 2\n0 0 1 3\n0 0 0 1\n");
  EXPECT_THAT(std::string(ReadMatrix4File(dir / "word.txt").status().message()), HasSubstr("word.txt:2"));
}

TEST(DatasetFilesTest, FileNameHelpers) {
  EXPECT_EQ(FileName("/a/b/tum_fr3/"), "tum_fr3");
  EXPECT_EQ(FileName("c.png"), "c.png");
  EXPECT_EQ(FileStem("1341847980.722988.png"), "1341847980.722988");
  EXPECT_EQ(LowerExtension("A.JPG"), ".jpg");
  EXPECT_EQ(LowerExtension("noext"), "");
}

}  // namespace
}  // namespace hislam
