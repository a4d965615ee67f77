#include "common/core/parallel.h"

#include <atomic>
#include <vector>

#include <gtest/gtest.h>

namespace hislam {
namespace {

TEST(ParallelForTest, VisitsEveryIndexExactlyOnce) {
  std::vector<std::atomic<int>> visits(10007);
  ParallelFor(static_cast<int64_t>(visits.size()), [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) visits[i].fetch_add(1);
  });
  for (const auto& v : visits) EXPECT_EQ(v.load(), 1);
}

TEST(ParallelForTest, DoesNothingWhenCountIsZero) {
  bool called = false;
  ParallelFor(0, [&](int64_t, int64_t) { called = true; });
  EXPECT_FALSE(called);
}

}  // namespace
}  // namespace hislam
