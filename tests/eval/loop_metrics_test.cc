#include "common/eval/loop_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "tests/test_util/scratch_dir.h"

namespace hislam {
namespace {

// A camera walking along x and turning about the vertical axis, one pose per second.
Trajectory Walk() {
  Trajectory t;
  for (int k = 0; k < 10; ++k) {
    const double yaw = k * 20.0 * M_PI / 180.0;
    t.push_back({static_cast<int64_t>(k) * 1000000000,
                 Se3d(So3d::Exp(Eigen::Vector3d(0.0, yaw, 0.0)), Eigen::Vector3d(0.3 * k, 0.0, 0.0))});
  }
  return t;
}

TEST(LoopMetricsTest, CountsPairsByDistanceAndViewAngle) {
  const int64_t s = 1000000000;
  // 0-1: 0.3 m, 20 degrees (true); 0-2: 0.6 m, 40 degrees (true); 0-3: 60 degrees (false); 0-9: 2.7 m
  // (false); 50 s: not in the reference.
  auto metrics = EvaluateLoops(Walk(), {{1 * s, 0}, {2 * s, 0}, {3 * s, 0}, {9 * s, 0}, {50 * s, 0}});
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  EXPECT_EQ(metrics->true_loops, 2);
  EXPECT_EQ(metrics->false_loops, 2);
  EXPECT_EQ(metrics->unassociated, 1);
  EXPECT_NEAR(metrics->pairs[1].distance_m, 0.6, 1e-9);
  EXPECT_NEAR(metrics->pairs[1].angle_deg, 40.0, 1e-6);
  LoopMetricsOptions bad;
  bad.max_angle_deg = 0.0;
  EXPECT_FALSE(EvaluateLoops(Walk(), {}, bad).ok());
}

TEST(LoopMetricsTest, ReadsTheLoopLinesOfLoopsTxt) {
  const std::string dir = testing::ScratchDir("loop_metrics").string();
  {
    std::ofstream f(dir + "/loops.txt");
    f << "# loop <query_id> ...\nloop 80 12 20.5 3.25 10.0 5.0 0.4 0.4\npgba 90 2 300 0 1 0.5 2 1.5 5 0.2 "
         "0.1 "
         "0.01\n";
  }
  auto pairs = ReadLoopPairs(dir + "/loops.txt");
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  ASSERT_EQ(pairs->size(), 1u);
  EXPECT_EQ((*pairs)[0].query_timestamp_ns, 20500000000);
  EXPECT_EQ((*pairs)[0].match_timestamp_ns, 3250000000);
  {
    std::ofstream f(dir + "/bad.txt");
    f << "loop 80 12 x\n";
  }
  EXPECT_EQ(ReadLoopPairs(dir + "/bad.txt").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadLoopPairs(dir + "/missing.txt").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace hislam
