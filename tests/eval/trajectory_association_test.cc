#include "common/eval/trajectory_association.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <vector>

namespace hislam {
namespace {

constexpr int64_t kMs = 1000000;  // nanoseconds per millisecond

Trajectory Stamps(const std::vector<int64_t>& stamps_ns) {
  Trajectory trajectory;
  for (const int64_t t : stamps_ns) {
    StampedPose pose;
    pose.timestamp_ns = t;
    trajectory.push_back(pose);
  }
  return trajectory;
}

// Literal transcription of the rule: for each iterated stamp, numpy.argmin over |searched - stamp| (first
// minimum), kept when <= max_diff.
void NaiveMatch(const std::vector<double>& iterated, const std::vector<double>& searched, double max_diff,
                std::vector<int64_t>* a, std::vector<int64_t>* b) {
  a->clear();
  b->clear();
  for (size_t i = 0; i < iterated.size(); ++i) {
    size_t best = 0;
    for (size_t j = 1; j < searched.size(); ++j) {
      if (std::abs(searched[j] - iterated[i]) < std::abs(searched[best] - iterated[i])) best = j;
    }
    if (std::abs(searched[best] - iterated[i]) <= max_diff) {
      a->push_back(static_cast<int64_t>(i));
      b->push_back(static_cast<int64_t>(best));
    }
  }
}

TEST(NanosecondsToSecondsTest, RoundsLikeParsingTheDecimalText) {
  EXPECT_EQ(NanosecondsToSeconds(1341847980722988000), std::strtod("1341847980.722988", nullptr));
  EXPECT_EQ(NanosecondsToSeconds(1341847980790000000), std::strtod("1341847980.79", nullptr));
  EXPECT_EQ(NanosecondsToSeconds(1), 1e-9);
  EXPECT_EQ(NanosecondsToSeconds(0), 0.0);
  EXPECT_EQ(NanosecondsToSeconds(-1500000000), -1.5);
  EXPECT_EQ(NanosecondsToSeconds(10 * kMs), 0.01);
}

TEST(AssociationTest, IteratesEstimateWhenLengthsAreEqual) {
  // est[1] is 20 ms away from everything: dropped. Equal lengths -> the estimate is the iterated side.
  const Trajectory ref = Stamps({0, 1000 * kMs, 2000 * kMs});
  const Trajectory est = Stamps({4 * kMs, 1020 * kMs, 2000 * kMs});
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(ref, est);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->estimate_iterated);
  EXPECT_EQ(a->estimate_indices, (std::vector<int64_t>{0, 2}));
  EXPECT_EQ(a->reference_indices, (std::vector<int64_t>{0, 2}));
}

TEST(AssociationTest, AllowsDuplicateMatchesOfTheLongerTrajectory) {
  // Both estimate stamps are nearest to reference pose 0: evo keeps both pairs.
  const Trajectory ref = Stamps({0, 1000 * kMs, 2000 * kMs, 3000 * kMs});
  const Trajectory est = Stamps({1 * kMs, 2 * kMs});
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(ref, est);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->estimate_indices, (std::vector<int64_t>{0, 1}));
  EXPECT_EQ(a->reference_indices, (std::vector<int64_t>{0, 0}));
}

TEST(AssociationTest, IteratesReferenceWhenEstimateIsLonger) {
  // Reference at 10 Hz, estimate at 100 Hz with a 3 ms offset: each reference pose gets the nearest estimate.
  std::vector<int64_t> ref_stamps, est_stamps;
  for (int i = 0; i < 10; ++i) ref_stamps.push_back(i * 100 * kMs);
  for (int i = 0; i < 100; ++i) est_stamps.push_back(i * 10 * kMs + 3 * kMs);
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(Stamps(ref_stamps), Stamps(est_stamps));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_FALSE(a->estimate_iterated);
  ASSERT_EQ(a->size(), 10u);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(a->reference_indices[i], i);
    EXPECT_EQ(a->estimate_indices[i], 10 * i);  // 3 ms after, the one 7 ms before is farther
  }
}

TEST(AssociationTest, KeepsDifferencesUpToAndIncludingMaxDt) {
  // |diff| == 0.01 s exactly is kept (<=), 10 ms + 1 ns is not.
  const Trajectory ref = Stamps({0, 5000 * kMs, 9000 * kMs});
  const Trajectory est = Stamps({10 * kMs, 5000 * kMs + 10 * kMs + 1, 9000 * kMs - 10 * kMs});
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(ref, est);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->estimate_indices, (std::vector<int64_t>{0, 2}));
  EXPECT_EQ(a->reference_indices, (std::vector<int64_t>{0, 2}));

  AssociationOptions loose;
  loose.max_time_difference_s = 0.02;
  const absl::StatusOr<TimeAssociation> b = AssociateTrajectories(ref, est, loose);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->size(), 3u);
}

TEST(AssociationTest, BreaksTiesTowardsTheFirstIndex) {
  // 5 ms is exactly between 0 and 10 ms (in double too): numpy.argmin returns the first, index 0.
  const absl::StatusOr<TimeAssociation> a =
      AssociateTrajectories(Stamps({0, 10 * kMs, 20 * kMs}), Stamps({5 * kMs}));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->reference_indices, (std::vector<int64_t>{0}));
  // Duplicate stamps in the longer trajectory: the first copy.
  const absl::StatusOr<TimeAssociation> b =
      AssociateTrajectories(Stamps({0, 1000 * kMs, 1000 * kMs, 2000 * kMs}), Stamps({1000 * kMs}));
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->reference_indices, (std::vector<int64_t>{1}));
  // Same when the reference is iterated (estimate longer).
  const absl::StatusOr<TimeAssociation> c =
      AssociateTrajectories(Stamps({5 * kMs}), Stamps({0, 10 * kMs, 20 * kMs}));
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->estimate_indices, (std::vector<int64_t>{0}));
}

TEST(AssociationTest, MatchesRealTumTimestampsAtFullPrecision) {
  // Stamps of the TUM magnitude (~1.3e9 s): a 9.9 ms offset is kept, 10.1 ms is not.
  const int64_t t0 = 1341847980722988000;
  const Trajectory ref = Stamps({t0, t0 + 1000 * kMs});
  const Trajectory est = Stamps({t0 + 9900000, t0 + 1000 * kMs + 10100000});
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(ref, est);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->estimate_indices, (std::vector<int64_t>{0}));
}

TEST(AssociationTest, AppliesTheTimeOffsetToTheEstimate) {
  const Trajectory ref = Stamps({0, 1000 * kMs, 2000 * kMs});
  const Trajectory est = Stamps({500 * kMs, 1500 * kMs, 2500 * kMs});
  EXPECT_FALSE(AssociateTrajectories(ref, est).ok());
  AssociationOptions options;
  options.time_offset_s = -0.5;
  const absl::StatusOr<TimeAssociation> a = AssociateTrajectories(ref, est, options);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->size(), 3u);
  // The offset still shifts the estimate when the estimate is the longer (searched) side.
  const Trajectory est_long = Stamps({500 * kMs, 1500 * kMs, 2500 * kMs, 3500 * kMs});
  const absl::StatusOr<TimeAssociation> b = AssociateTrajectories(ref, est_long, options);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->estimate_indices, (std::vector<int64_t>{0, 1, 2}));
}

TEST(AssociationTest, FailsWithoutMatchesOrPoses) {
  const absl::StatusOr<TimeAssociation> none = AssociateTrajectories(Stamps({0}), Stamps({1000 * kMs}));
  EXPECT_EQ(none.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(std::string(none.status().message()).find("no matching timestamps"), std::string::npos);
  EXPECT_FALSE(AssociateTrajectories(Stamps({}), Stamps({0})).ok());
  EXPECT_FALSE(AssociateTrajectories(Stamps({0}), Stamps({})).ok());
  AssociationOptions bad;
  bad.max_time_difference_s = -1.0;
  EXPECT_FALSE(AssociateTrajectories(Stamps({0}), Stamps({0}), bad).ok());
}

TEST(MatchTimeIndicesTest, AgreesWithExhaustiveArgMinOnRandomStamps) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const int n_iter = 1 + static_cast<int>(rng() % 40);
    const int n_search = 1 + static_cast<int>(rng() % 60);
    // Coarse 5 ms grid around a TUM-like epoch: many exact ties and duplicate stamps.
    std::uniform_int_distribution<int> tick(0, 80);
    std::vector<double> iterated(n_iter), searched(n_search);
    for (double& t : iterated) t = NanosecondsToSeconds(1341847980000000000 + tick(rng) * 5 * kMs);
    for (double& t : searched) t = NanosecondsToSeconds(1341847980000000000 + tick(rng) * 5 * kMs);
    if (trial % 2 == 0) std::sort(searched.begin(), searched.end());  // fast path; odd trials: unsorted
    const double max_diff = (trial % 3) * 0.005;
    std::vector<int64_t> a, b, na, nb;
    MatchTimeIndices(iterated, searched, max_diff, &a, &b);
    NaiveMatch(iterated, searched, max_diff, &na, &nb);
    ASSERT_EQ(a, na) << "trial " << trial;
    ASSERT_EQ(b, nb) << "trial " << trial;
  }
}

}  // namespace
}  // namespace hislam
