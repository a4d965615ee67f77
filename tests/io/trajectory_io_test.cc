#include "tests/test_util/scratch_dir.h"
#include "common/io/trajectory_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "absl/strings/match.h"
#include "common/io/image_codec.h"

namespace hislam {
namespace {

std::string TempPath(const std::string& name) {
  const std::string dir = hislam::testing::ScratchDir("hislam_io_trajectory_test").string();
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

std::string WriteText(const std::string& name, const std::string& text) {
  const std::string path = TempPath(name);
  EXPECT_TRUE(WriteFileBytes(path, std::vector<uint8_t>(text.begin(), text.end())).ok());
  return path;
}

int64_t Parse(const std::string& text) {
  absl::StatusOr<int64_t> ns = ParseSecondsToNanoseconds(text);
  EXPECT_TRUE(ns.ok()) << text << ": " << ns.status();
  return ns.ok() ? *ns : -12345;
}

TEST(TrajectoryIoTest, ParsesDecimalSecondsExactly) {
  EXPECT_EQ(Parse("1341847980.722988"), 1341847980722988000);
  EXPECT_EQ(Parse("1341847980.7900"), 1341847980790000000);
  EXPECT_EQ(Parse("1305031102.175304"), 1305031102175304000);
  EXPECT_EQ(Parse("0.5"), 500000000);
  EXPECT_EQ(Parse("-1.25"), -1250000000);
  EXPECT_EQ(Parse("+3.000000001"), 3000000001);
  EXPECT_EQ(Parse("12"), 12000000000);
  EXPECT_EQ(Parse("12."), 12000000000);
  EXPECT_EQ(Parse(".25"), 250000000);
  EXPECT_EQ(Parse("0"), 0);
  EXPECT_EQ(Parse("-0.0"), 0);
  EXPECT_EQ(Parse("000123.000000456"), 123000000456);
  EXPECT_EQ(Parse("0.000000001"), 1);
  EXPECT_EQ(Parse("  7.5\t"), 7500000000);  // surrounding white space is tolerated
}

TEST(TrajectoryIoTest, RoundsDigitsBeyondNanoseconds) {
  EXPECT_EQ(Parse("0.0000000014"), 1);
  EXPECT_EQ(Parse("0.0000000015"), 2);
  EXPECT_EQ(Parse("0.0000000004999"), 0);
  EXPECT_EQ(Parse("-0.0000000016"), -2);
  EXPECT_EQ(Parse("1.9999999999"), 2000000000);  // the carry reaches the seconds
  EXPECT_EQ(Parse("1341847980.7229881234"), 1341847980722988123);
}

TEST(TrajectoryIoTest, ParsesExponentFormExactly) {
  EXPECT_EQ(Parse("1e-3"), 1000000);
  EXPECT_EQ(Parse("1.5e-3"), 1500000);
  EXPECT_EQ(Parse("1.341847980722988e9"), 1341847980722988000);
  EXPECT_EQ(Parse("1341847980722988e-6"), 1341847980722988000);
  EXPECT_EQ(Parse("2E+2"), 200000000000);
  EXPECT_EQ(Parse("-2.5e0"), -2500000000);
  EXPECT_EQ(Parse("5e-10"), 1);  // 0.5 ns rounds away from zero
  EXPECT_EQ(Parse("1e-100000000000"), 0);
  EXPECT_EQ(Parse("0e999999"), 0);
}

TEST(TrajectoryIoTest, HandlesTheInt64Limits) {
  EXPECT_EQ(Parse("9223372036.854775807"), std::numeric_limits<int64_t>::max());
  EXPECT_EQ(Parse("-9223372036.854775808"), std::numeric_limits<int64_t>::min());
  for (const char* text : {"9223372036.854775808", "-9223372036.854775809", "9223372037", "1e10", "1e20",
                           "99999999999999999999999999", "1e999999999999"}) {
    absl::StatusOr<int64_t> ns = ParseSecondsToNanoseconds(text);
    ASSERT_FALSE(ns.ok()) << text << " -> " << *ns;
    EXPECT_TRUE(absl::StrContains(ns.status().message(), "range")) << ns.status();
  }
}

TEST(TrajectoryIoTest, RejectsMalformedTimestamps) {
  for (const char* text : {"",    " ",    "abc", ".",   "-",    "+",   "1e",  "1e+", "e5",   "1.2.3",
                           "1,5", "0x10", "nan", "inf", "-inf", "1 2", "--1", "+-1", "1.5s", "1e5.5"}) {
    absl::StatusOr<int64_t> ns = ParseSecondsToNanoseconds(text);
    EXPECT_FALSE(ns.ok()) << "'" << text << "' -> " << *ns;
    if (!ns.ok()) {
      EXPECT_TRUE(absl::StrContains(ns.status().message(), text)) << ns.status();
    }
  }
}

TEST(TrajectoryIoTest, FormatsAndParsesBack) {
  EXPECT_EQ(FormatNanosecondsAsSeconds(1341847980722988000), "1341847980.722988000");
  EXPECT_EQ(FormatNanosecondsAsSeconds(0), "0.000000000");
  EXPECT_EQ(FormatNanosecondsAsSeconds(1), "0.000000001");
  EXPECT_EQ(FormatNanosecondsAsSeconds(-1250000000), "-1.250000000");
  EXPECT_EQ(FormatNanosecondsAsSeconds(-5), "-0.000000005");
  EXPECT_EQ(FormatNanosecondsAsSeconds(std::numeric_limits<int64_t>::min()), "-9223372036.854775808");
  std::mt19937_64 rng(1);
  for (int i = 0; i < 10000; ++i) {
    const int64_t ns = static_cast<int64_t>(rng());
    EXPECT_EQ(Parse(FormatNanosecondsAsSeconds(ns)), ns);
  }
}

TEST(TrajectoryIoTest, ReadsTumGroundTruth) {
  const std::string path = std::string(HISLAM_SHARED_DATA_DIR) + "/tum_fr3_long_office_17/groundtruth.txt";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not found";
  absl::StatusOr<Trajectory> trajectory = ReadTumTrajectory(path);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  ASSERT_EQ(trajectory->size(), 8710u);
  // First data line: 1341847980.7900 -0.6832 2.6909 1.7373 0.0003 0.8617 -0.5072 -0.0145
  const StampedPose& first = trajectory->front();
  EXPECT_EQ(first.timestamp_ns, 1341847980790000000);
  EXPECT_DOUBLE_EQ(first.world_from_camera.translation().x(), -0.6832);
  EXPECT_DOUBLE_EQ(first.world_from_camera.translation().y(), 2.6909);
  EXPECT_DOUBLE_EQ(first.world_from_camera.translation().z(), 1.7373);
  const Eigen::Quaterniond& q = first.world_from_camera.rotation().quaternion();
  const double norm = std::sqrt(0.0003 * 0.0003 + 0.8617 * 0.8617 + 0.5072 * 0.5072 + 0.0145 * 0.0145);
  EXPECT_NEAR(q.x(), 0.0003 / norm, 1e-15);
  EXPECT_NEAR(q.y(), 0.8617 / norm, 1e-15);
  EXPECT_NEAR(q.z(), -0.5072 / norm, 1e-15);
  EXPECT_NEAR(q.w(), -0.0145 / norm, 1e-15);
  EXPECT_NEAR(q.norm(), 1.0, 1e-15);
  EXPECT_EQ(trajectory->back().timestamp_ns, 1341848067879500000);  // last line: 1341848067.8795
  for (size_t i = 1; i < trajectory->size(); ++i) {
    ASSERT_GT((*trajectory)[i].timestamp_ns, (*trajectory)[i - 1].timestamp_ns) << i;
  }

  // Write and read back: identical timestamps, translations and (unit) quaternions.
  const std::string copy = TempPath("groundtruth_copy.txt");
  ASSERT_TRUE(WriteTumTrajectory(copy, *trajectory).ok());
  absl::StatusOr<Trajectory> again = ReadTumTrajectory(copy);
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_EQ(again->size(), trajectory->size());
  for (size_t i = 0; i < trajectory->size(); ++i) {
    const StampedPose& a = (*trajectory)[i];
    const StampedPose& b = (*again)[i];
    ASSERT_EQ(a.timestamp_ns, b.timestamp_ns);
    ASSERT_EQ(a.world_from_camera.translation(), b.world_from_camera.translation()) << i;
    ASSERT_TRUE(a.world_from_camera.rotation().quaternion().coeffs().isApprox(
        b.world_from_camera.rotation().quaternion().coeffs(), 1e-15))
        << i;
  }
}

TEST(TrajectoryIoTest, RoundTripsArbitraryDoublesExactly) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  Trajectory trajectory;
  for (int i = 0; i < 500; ++i) {
    StampedPose pose;
    pose.timestamp_ns = static_cast<int64_t>(rng() >> 2) - (int64_t{1} << 60);
    const Eigen::Vector3d t(uniform(rng) * 1e3, uniform(rng) * 1e-7, uniform(rng));
    const Eigen::Quaterniond q(uniform(rng), uniform(rng), uniform(rng), uniform(rng));
    pose.world_from_camera = Se3d(q, t);
    trajectory.push_back(pose);
  }
  const std::string path = TempPath("random.txt");
  ASSERT_TRUE(WriteTumTrajectory(path, trajectory).ok());
  absl::StatusOr<Trajectory> read = ReadTumTrajectory(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), trajectory.size());
  for (size_t i = 0; i < trajectory.size(); ++i) {
    EXPECT_EQ((*read)[i].timestamp_ns, trajectory[i].timestamp_ns);
    // Positions are written with the shortest decimal that reads back bit-identical.
    EXPECT_EQ((*read)[i].world_from_camera.translation(), trajectory[i].world_from_camera.translation());
    EXPECT_TRUE((*read)[i].world_from_camera.rotation().quaternion().coeffs().isApprox(
        trajectory[i].world_from_camera.rotation().quaternion().coeffs(), 1e-15));
  }
}

TEST(TrajectoryIoTest, AcceptsCommentsBlankLinesAndSeparators) {
  const std::string path = WriteText("mixed.txt",
                                     "# a comment\n"
                                     "\n"
                                     "   \t\n"
                                     "1.5 1 2 3 0 0 0 1\r\n"
                                     "  # indented comment\n"
                                     "2.5\t4\t5\t6\t0\t0\t0\t2\n"
                                     "3.5,7,8,9,0,0,1,0\n"
                                     "4.5, -1e-3 ,+2, 3.25e1 , 0 , 3 , 0 , 4");  // no final newline
  absl::StatusOr<Trajectory> trajectory = ReadTumTrajectory(path);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  ASSERT_EQ(trajectory->size(), 4u);
  EXPECT_EQ((*trajectory)[0].timestamp_ns, 1500000000);
  EXPECT_EQ((*trajectory)[0].world_from_camera.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ((*trajectory)[1].world_from_camera.rotation().quaternion().w(), 1.0);  // (0 0 0 2) normalised
  EXPECT_EQ((*trajectory)[2].world_from_camera.rotation().quaternion().z(), 1.0);
  EXPECT_EQ((*trajectory)[3].world_from_camera.translation(), Eigen::Vector3d(-1e-3, 2, 32.5));
  // qx qy qz qw = 0 3 0 4 -> y 0.6, w 0.8: the file order is x y z w.
  EXPECT_DOUBLE_EQ((*trajectory)[3].world_from_camera.rotation().quaternion().y(), 0.6);
  EXPECT_DOUBLE_EQ((*trajectory)[3].world_from_camera.rotation().quaternion().w(), 0.8);
  EXPECT_TRUE(ReadTumTrajectory(WriteText("empty.txt", "")).value().empty());
}

void ExpectError(const std::string& name, const std::string& text, const std::string& expected) {
  const std::string path = WriteText(name, text);
  absl::StatusOr<Trajectory> trajectory = ReadTumTrajectory(path);
  ASSERT_FALSE(trajectory.ok()) << name;
  EXPECT_TRUE(absl::StrContains(trajectory.status().message(), expected))
      << "expected '" << expected << "' in: " << trajectory.status();
}

TEST(TrajectoryIoTest, ReportsBadLinesWithPathAndLine) {
  const std::string good = "1 0 0 0 0 0 0 1\n";
  ExpectError("seven.txt", "# header\n" + good + "2 0 0 0 0 0 1\n",
              TempPath("seven.txt") + ":3: expected 8 values, got 7");
  ExpectError("nine.txt", good + "2 0 0 0 0 0 0 1 5\n",
              TempPath("nine.txt") + ":2: expected 8 values, got 9");
  ExpectError("nan.txt", good + good + "3 0 nan 0 0 0 0 1\n", TempPath("nan.txt") + ":3:");
  ExpectError("nan_quat.txt", "3 0 0 0 0 0 0 NaN\n", TempPath("nan_quat.txt") + ":1:");
  ExpectError("inf.txt", "3 0 inf 0 0 0 0 1\n", "not a finite number");
  ExpectError("word.txt", "3 0 x 0 0 0 0 1\n", "'x'");
  ExpectError("zero_quat.txt", good + "2 1 2 3 0 0 0 0\n",
              TempPath("zero_quat.txt") + ":2: quaternion has zero norm");
  ExpectError("bad_time.txt", "abc 0 0 0 0 0 0 1\n",
              TempPath("bad_time.txt") + ":1: invalid timestamp 'abc'");
  ExpectError("huge_time.txt", "1e30 0 0 0 0 0 0 1\n", ":1:");
  // A line number that counts comment and blank lines and the \r\n endings of Windows files.
  ExpectError("crlf.txt", "# c\r\n\r\n" + good + "1 2\r\n",
              TempPath("crlf.txt") + ":4: expected 8 values, got 2");
  absl::StatusOr<Trajectory> missing = ReadTumTrajectory(TempPath("missing.txt"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

TEST(TrajectoryIoTest, RefusesToWriteNonFinitePoses) {
  Trajectory trajectory(1);
  trajectory[0].world_from_camera.translation().x() = std::numeric_limits<double>::quiet_NaN();
  const absl::Status status = WriteTumTrajectory(TempPath("nan_out.txt"), trajectory);
  ASSERT_FALSE(status.ok());
  EXPECT_TRUE(absl::StrContains(status.message(), "nan_out.txt")) << status;
}

}  // namespace
}  // namespace hislam

namespace hislam {
namespace {

TEST(TrajectoryIoTest, ReadsRedwoodLogWithFrameIndexTimestamps) {
  // Frame 0 at the identity, frame 3 turned 90 degrees about z and moved.
  const std::string path = WriteText("traj.log",
                                     "0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"
                                     "3 3 4\n0 -1 0 0.5\n1 0 0 -0.25\n0 0 1 2\n0 0 0 1\n");
  absl::StatusOr<Trajectory> trajectory = ReadRedwoodLogTrajectory(path, 30.0);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  ASSERT_EQ(trajectory->size(), 2u);
  EXPECT_EQ((*trajectory)[0].timestamp_ns, 0);
  EXPECT_EQ((*trajectory)[1].timestamp_ns, 100000000);  // 3 / 30 s
  const Se3d& pose = (*trajectory)[1].world_from_camera;
  EXPECT_NEAR((pose.translation() - Eigen::Vector3d(0.5, -0.25, 2.0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((pose * Eigen::Vector3d::UnitX() - pose.translation() - Eigen::Vector3d::UnitY()).norm(), 0.0,
              1e-12);
}

TEST(TrajectoryIoTest, RejectsBadRedwoodLogs) {
  const std::string truncated = WriteText("short.log", "0 0 1\n1 0 0 0\n0 1 0 0\n");
  EXPECT_TRUE(absl::IsInvalidArgument(ReadRedwoodLogTrajectory(truncated, 30.0).status()));
  const std::string scaled = WriteText("scaled.log", "0 0 1\n2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n");
  const absl::Status status = ReadRedwoodLogTrajectory(scaled, 30.0).status();
  EXPECT_TRUE(absl::IsInvalidArgument(status));
  EXPECT_TRUE(absl::StrContains(status.message(), "scaled.log:1")) << status;
  EXPECT_TRUE(absl::IsInvalidArgument(ReadRedwoodLogTrajectory(scaled, 0.0).status()));
}

}  // namespace
}  // namespace hislam
