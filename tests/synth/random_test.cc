#include "common/synth/random.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace hislam {
namespace {

TEST(RandomTest, SameSeedGivesSameSequence) {
  Random a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    const double x = a.Uniform();
    EXPECT_EQ(x, b.Uniform());
    differs |= x != c.Uniform();
  }
  EXPECT_TRUE(differs);
}

TEST(RandomTest, MatchesTheStandardEngineBits) {
  // Uniform() is defined on the portable mt19937_64 output: the top 53 bits scaled by 2^-53.
  std::mt19937_64 engine(7);
  Random random(7);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(random.Uniform(), static_cast<double>(engine() >> 11) / 9007199254740992.0);
  }
}

TEST(RandomTest, UniformIntCoversInclusiveRangeEvenly) {
  Random random(3);
  std::vector<int> counts(5, 0);
  for (int i = 0; i < 50000; ++i) {
    const int v = random.UniformInt(-2, 2);
    ASSERT_GE(v, -2);
    ASSERT_LE(v, 2);
    ++counts[v + 2];
  }
  for (int c : counts) EXPECT_NEAR(c, 10000, 400);
}

TEST(RandomTest, NormalHasRequestedMoments) {
  Random random(11);
  double sum = 0.0, sum_sq = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double v = random.Normal(2.0, 3.0);
    sum += v;
    sum_sq += v * v;
  }
  const double mean = sum / n;
  EXPECT_NEAR(mean, 2.0, 0.05);
  EXPECT_NEAR(std::sqrt(sum_sq / n - mean * mean), 3.0, 0.05);
}

TEST(RandomTest, HashNoiseIsStandardNormalAndStateless) {
  double sum = 0.0, sum_sq = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double v = HashToNormal(static_cast<uint64_t>(i));
    sum += v;
    sum_sq += v * v;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.02);
  EXPECT_NEAR(sum_sq / n, 1.0, 0.03);
  EXPECT_EQ(HashToNormal(12345), HashToNormal(12345));
  EXPECT_NE(StreamSeed(1, 1), StreamSeed(1, 2));
  EXPECT_NE(StreamSeed(1, 1), StreamSeed(2, 1));
}

}  // namespace
}  // namespace hislam
