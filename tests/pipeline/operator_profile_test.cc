#include "common/pipeline/operator_profile.h"

#include <ATen/record_function.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <string>
#include <vector>

namespace hislam {
namespace {

const ProfileTotal* Find(const std::vector<ProfileTotal>& totals, const std::string& name) {
  auto it = std::find_if(totals.begin(), totals.end(), [&](const ProfileTotal& t) { return t.name == name; });
  return it == totals.end() ? nullptr : &*it;
}

TEST(OperatorProfileTest, RecordsTheMarkedScopeAndTheOperatorsInsideIt) {
  const absl::Status started = StartOperatorProfile(/*with_cuda=*/false);
  if (absl::IsUnavailable(started)) GTEST_SKIP() << started;  // HISLAM_OPERATOR_PROFILE=OFF
  ASSERT_TRUE(started.ok()) << started;
  {
    RECORD_USER_SCOPE("hislam.test.product");
    const torch::Tensor a = torch::rand({64, 64});
    const torch::Tensor b = torch::matmul(a, a).sum();
    EXPECT_GT(b.item<float>(), 0.0f);
  }
  const torch::Tensor outside = torch::ones({4}) * 2;  // after the scope: recorded, not inside it
  absl::StatusOr<std::vector<ProfiledEvent>> events = StopOperatorProfile();
  ASSERT_TRUE(events.ok()) << events.status();
  const ProfileSummary summary = SummarizeProfile(*events);
  const ProfileTotal* scope = Find(summary.scopes, "hislam.test.product");
  ASSERT_NE(scope, nullptr);
  EXPECT_EQ(scope->count, 1);
  EXPECT_NE(Find(summary.host, "aten::matmul"), nullptr);
  EXPECT_NE(Find(summary.host, "aten::mul"), nullptr);
  EXPECT_EQ(summary.device_events, 0);
  // Self times add up to at most the profiled window: nothing is counted twice.
  double self_ms = 0.0;
  for (const ProfileTotal& total : summary.host) self_ms += total.milliseconds;
  EXPECT_LE(self_ms, summary.window_ms + 1e-3);
  EXPECT_GE(summary.window_ms, scope->milliseconds);
}

TEST(OperatorProfileTest, RefusesASecondProfileAndAStopWithoutStart) {
  EXPECT_EQ(StopOperatorProfile().status().code(), absl::StatusCode::kFailedPrecondition);
  const absl::Status started = StartOperatorProfile(false);
  if (absl::IsUnavailable(started)) GTEST_SKIP() << started;
  ASSERT_TRUE(started.ok()) << started;
  EXPECT_EQ(StartOperatorProfile(false).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(StopOperatorProfile().ok());
  EXPECT_EQ(StopOperatorProfile().status().code(), absl::StatusCode::kFailedPrecondition);
  // A new profile can start after the stop.
  ASSERT_TRUE(StartOperatorProfile(false).ok());
  EXPECT_TRUE(StopOperatorProfile().ok());
}

TEST(OperatorProfileTest, SelfTimeTakesNestedEventsOffTheirParentAndDeviceTimeIsTheUnion) {
  const std::vector<ProfiledEvent> events = {
      {"hislam.step", false, 0, 100, 1},  // encloses everything of thread 1
      {"aten::mm", false, 10, 30, 1},     // its own 30 minus the launch inside it
      {"cudaLaunchKernel", false, 15, 5, 1},
      {"aten::add", false, 50, 20, 1},
      {"aten::add", false, 0, 40, 2},               // another thread: not nested in thread 1's events
      {"cudaStreamSynchronize", false, 80, 10, 1},  // inside the scope: a wait
      {"gemm", true, 20, 40, 0},
      {"gemm", true, 30, 20, 0},  // overlaps the first: the union counts it once
      {"add", true, 90, 30, 0},
      {"hislam.step", true, 20, 100, 0},  // the scope's device span: neither a kernel nor busy time
  };
  const ProfileSummary summary = SummarizeProfile(events);
  EXPECT_DOUBLE_EQ(summary.window_ms, 0.120);
  EXPECT_DOUBLE_EQ(summary.device_busy_ms, 0.070);  // [20, 60) and [90, 120)
  EXPECT_EQ(summary.device_events, 3);
  EXPECT_EQ(summary.host_events, 6);
  ASSERT_NE(Find(summary.host, "hislam.step"), nullptr);
  EXPECT_DOUBLE_EQ(Find(summary.host, "hislam.step")->milliseconds, 0.040);  // 100 - 30 - 20 - 10
  EXPECT_DOUBLE_EQ(Find(summary.host, "aten::mm")->milliseconds, 0.025);
  EXPECT_DOUBLE_EQ(Find(summary.host, "cudaLaunchKernel")->milliseconds, 0.005);
  EXPECT_DOUBLE_EQ(Find(summary.host, "aten::add")->milliseconds, 0.060);
  EXPECT_EQ(Find(summary.host, "aten::add")->count, 2);
  EXPECT_DOUBLE_EQ(Find(summary.device, "gemm")->milliseconds, 0.060);
  EXPECT_EQ(Find(summary.device, "gemm")->count, 2);
  EXPECT_EQ(summary.device.front().name, "gemm");  // largest first
  ASSERT_EQ(summary.device_scopes.size(), 1u);
  EXPECT_DOUBLE_EQ(summary.device_scopes[0].milliseconds, 0.100);
  ASSERT_EQ(summary.scopes.size(), 1u);
  EXPECT_DOUBLE_EQ(summary.scopes[0].milliseconds, 0.100);  // inclusive
  EXPECT_EQ(summary.scopes[0].launches, 1);                 // the launch inside aten::mm counts too
  EXPECT_EQ(summary.scopes[0].waits, 1);
  EXPECT_DOUBLE_EQ(summary.scopes[0].wait_ms, 0.010);
}

TEST(OperatorProfileTest, ChromeTraceEscapesNamesAndKeepsEveryEvent) {
  const std::vector<ProfiledEvent> events = {{"void k<\"a\\b\">()", true, 5, 7, 0},
                                             {"aten::mm", false, 1, 2, 3}};
  const std::string json = ProfileToChromeTrace(events);
  EXPECT_NE(json.find(R"x("name":"void k<\"a\\b\">()","ph":"X","ts":5,"dur":7,"pid":1,"tid":0)x"),
            std::string::npos)
      << json;
  EXPECT_NE(json.find(R"("name":"aten::mm","ph":"X","ts":1,"dur":2,"pid":0,"tid":3)"), std::string::npos);
  EXPECT_EQ(json.rfind("{\"traceEvents\":[", 0), 0u);
}

}  // namespace
}  // namespace hislam
