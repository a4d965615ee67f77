// Keyframe graph: temporal and proximity edges (threshold, NMS, cap), deactivation with stored measurements
// and re-indexing, on the CPU and on CUDA when available.
#include "common/tracking/keyframe_graph.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/types.h>

#include <cmath>
#include <limits>
#include <set>
#include <tuple>
#include <utility>
#include <vector>

namespace hislam {
namespace {

constexpr int64_t kH = 3;
constexpr int64_t kW = 4;
using EdgeSet = std::set<std::pair<int64_t, int64_t>>;

EdgeSet Edges(const KeyframeEdges& edges) {
  EdgeSet set;
  for (int64_t e = 0; e < edges.size(); ++e) set.emplace(edges.ii[e], edges.jj[e]);
  return set;
}

class KeyframeGraphTest : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    if (GetParam() && !torch::cuda::is_available()) GTEST_SKIP() << "CUDA is not available";
  }
  torch::Device device() const { return GetParam() ? torch::kCUDA : torch::kCPU; }
  KeyframeGraphOptions Options() const {
    KeyframeGraphOptions options;
    options.device = device();
    options.depth_height = kH;
    options.depth_width = kW;
    return options;
  }
  // Distance matrix over keyframes [0, n) x [0, n), +inf except the given entries.
  torch::Tensor Distances(int64_t n, const std::vector<std::tuple<int64_t, int64_t, double>>& entries) const {
    torch::Tensor d = torch::full({n, n}, std::numeric_limits<double>::infinity(), torch::kFloat32);
    for (const auto& [i, j, value] : entries) d[i][j] = value;
    return d.to(device());
  }
  // Measurements that identify their edge: targets = 100 i + j, weights = i / 100.
  void SetIdentifyingMeasurements(KeyframeGraph& graph) const {
    const int64_t e = graph.num_active();
    torch::Tensor targets = torch::zeros({e, kH, kW, 2}, torch::kFloat32);
    torch::Tensor weights = torch::zeros({e, kH, kW, 2}, torch::kFloat32);
    for (int64_t k = 0; k < e; ++k) {
      targets[k].fill_(100.0 * graph.active().ii[k] + graph.active().jj[k]);
      weights[k].fill_(graph.active().ii[k] / 100.0);
    }
    ASSERT_TRUE(graph.UpdateMeasurements(targets.to(device()), weights.to(device())).ok());
  }
  void ExpectIdentifyingMeasurements(const KeyframeEdges& edges, int64_t offset_keyframe = -1) const {
    for (int64_t k = 0; k < edges.size(); ++k) {
      // offset_keyframe >= 0: indices above it were decremented after the measurements were stored.
      int64_t i = edges.ii[k], j = edges.jj[k];
      if (offset_keyframe >= 0) {
        i += i >= offset_keyframe ? 1 : 0;
        j += j >= offset_keyframe ? 1 : 0;
      }
      const torch::Tensor t = edges.targets[k].to(torch::kCPU);
      EXPECT_FLOAT_EQ(t.min().item<float>(), 100.0f * i + j) << "edge " << edges.ii[k] << "->" << edges.jj[k];
      EXPECT_FLOAT_EQ(t.max().item<float>(), 100.0f * i + j);
      EXPECT_NEAR(edges.weights[k].to(torch::kCPU).mean().item<float>(), i / 100.0, 1e-6);
    }
  }
};

TEST_P(KeyframeGraphTest, AddsTemporalEdgesBothWaysWithinRadius) {
  auto graph = KeyframeGraph::Create(Options());
  ASSERT_TRUE(graph.ok()) << graph.status();
  const std::vector<int64_t> expected_added = {0, 2, 4, 4, 4};
  for (int64_t k = 0; k < 5; ++k) {
    auto added = graph->AddTemporalEdges(k);
    ASSERT_TRUE(added.ok());
    EXPECT_EQ(*added, expected_added[k]) << "keyframe " << k;
  }
  EdgeSet expected;
  for (int64_t i = 0; i < 5; ++i) {
    for (int64_t j = 0; j < 5; ++j) {
      if (i != j && std::abs(i - j) <= 2) expected.emplace(i, j);
    }
  }
  EXPECT_EQ(Edges(graph->active()), expected);
  EXPECT_EQ(graph->num_inactive(), 0);
  EXPECT_EQ(*graph->AddTemporalEdges(4), 0);  // no duplicates
  EXPECT_EQ(graph->ActiveIi().device().type(), device().type());
  EXPECT_EQ(graph->ActiveIi().size(0), 14);
}

TEST_P(KeyframeGraphTest, ProximityRespectsThresholdAndTemporalBand) {
  KeyframeGraphOptions options = Options();
  options.nms_radius = 0;
  options.max_factors = 0;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  // (9, 2) below the threshold 16, (9, 4) above it, (9, 8) and (9, 7) inside the temporal band, (2, 9) the
  // wrong way round (only older targets are candidates), (9, 5) NaN.
  torch::Tensor d =
      Distances(10, {{9, 2, 5.0}, {9, 4, 16.5}, {9, 8, 1.0}, {9, 7, 1.0}, {2, 9, 1.0}, {9, 5, NAN}});
  auto added = graph->AddProximityEdges(0, 0, d);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_EQ(*added, 2);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{9, 2}, {2, 9}}));

  // Offsets of the matrix: rows are keyframes 8..9, columns 0..3.
  auto graph2 = KeyframeGraph::Create(options);
  torch::Tensor sub = torch::full({2, 4}, 20.0, torch::kFloat64);
  sub[1][3] = 3.0;  // (9, 3)
  sub[0][0] = 4.0;  // (8, 0)
  ASSERT_EQ(*graph2->AddProximityEdges(8, 0, sub.to(device())), 4);
  EXPECT_EQ(Edges(graph2->active()), EdgeSet({{9, 3}, {3, 9}, {8, 0}, {0, 8}}));
}

TEST_P(KeyframeGraphTest, ProximitySkipsPairsBeyondTheMaximumIndexGap) {
  KeyframeGraphOptions options = Options();
  options.nms_radius = 0;
  options.max_factors = 0;
  options.max_proximity_index_gap = 5;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  // (9, 4) is 5 apart: kept; (9, 3) and (9, 0) are a revisit apart: skipped whatever their distance.
  torch::Tensor d = Distances(10, {{9, 4, 5.0}, {9, 3, 1.0}, {9, 0, 0.5}});
  auto added = graph->AddProximityEdges(0, 0, d);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_EQ(*added, 2);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{9, 4}, {4, 9}}));

  options.max_proximity_index_gap = -1;
  EXPECT_EQ(KeyframeGraph::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_P(KeyframeGraphTest, SuppressesNeighboursOfExistingAndSelectedEdges) {
  KeyframeGraphOptions options = Options();
  options.max_factors = 0;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  ASSERT_TRUE(graph->AddEdges({7}, {0}).ok());     // an existing edge
  torch::Tensor d = Distances(10, {{9, 2, 5.0},    // taken first (smallest)
                                   {9, 3, 6.0},    // |j - 2| = 1: suppressed by (9, 2)
                                   {8, 2, 7.0},    // |i - 9| = 1: suppressed
                                   {9, 5, 8.0},    // far enough: taken
                                   {6, 1, 1.0},    // next to the existing (7, 0): suppressed
                                   {6, 3, 9.0}});  // taken
  auto added = graph->AddProximityEdges(0, 0, d);
  ASSERT_TRUE(added.ok());
  EXPECT_EQ(*added, 6);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{7, 0}, {9, 2}, {2, 9}, {9, 5}, {5, 9}, {6, 3}, {3, 6}}));

  // Radius 0 keeps the neighbours.
  options.nms_radius = 0;
  auto loose = KeyframeGraph::Create(options);
  ASSERT_EQ(*loose->AddProximityEdges(0, 0, d), 12);
}

TEST_P(KeyframeGraphTest, CapsFactorsKeepingSmallestDistancesAndNewestEdges) {
  KeyframeGraphOptions options = Options();
  options.nms_radius = 0;
  options.max_factors = 4;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  torch::Tensor d = Distances(10, {{9, 0, 3.0}, {9, 2, 1.0}, {8, 4, 2.0}});
  ASSERT_EQ(*graph->AddProximityEdges(0, 0, d), 4);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{9, 2}, {2, 9}, {8, 4}, {4, 8}}));

  // Older measured edges give way to new ones and are kept as inactive.
  SetIdentifyingMeasurements(*graph);  // ages 1
  ASSERT_EQ(*graph->AddTemporalEdges(10), 4);
  EXPECT_EQ(graph->num_active(), 8);  // AddEdges does not cap
  EXPECT_EQ(graph->EnforceMaxFactors(), 4);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{10, 8}, {8, 10}, {10, 9}, {9, 10}}));
  EXPECT_EQ(Edges(graph->inactive()), EdgeSet({{9, 2}, {2, 9}, {8, 4}, {4, 8}}));
  ExpectIdentifyingMeasurements(graph->inactive());
}

TEST_P(KeyframeGraphTest, WindowRemovalMovesEdgesToInactiveWithTheirMeasurements) {
  KeyframeGraphOptions options = Options();
  options.window_size = 3;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  for (int64_t k = 0; k < 5; ++k) ASSERT_TRUE(graph->AddTemporalEdges(k).ok());
  SetIdentifyingMeasurements(*graph);
  EXPECT_EQ(graph->DeactivateOutsideWindow(5), 8);  // window [2, 5): edges touching 0 or 1
  for (int64_t e = 0; e < graph->num_active(); ++e) {
    EXPECT_GE(std::min(graph->active().ii[e], graph->active().jj[e]), 2);
  }
  EXPECT_EQ(graph->num_active(), 6);
  EXPECT_EQ(graph->num_inactive(), 8);
  EXPECT_EQ(graph->inactive().targets.size(0), 8);
  EXPECT_EQ(graph->inactive().targets.device().type(), device().type());
  ExpectIdentifyingMeasurements(graph->inactive());
  ExpectIdentifyingMeasurements(graph->active());
  for (int64_t age : graph->inactive().age) EXPECT_EQ(age, 1);
  auto old = graph->InactiveEdgesInWindow(0, 2);
  ASSERT_TRUE(old.ok());
  EXPECT_EQ(old->ii.size(0), 2);  // (0, 1) and (1, 0)
  EXPECT_EQ(old->targets.size(0), 2);

  // Age-based retirement.
  SetIdentifyingMeasurements(*graph);  // active ages 2
  ASSERT_TRUE(graph->AddTemporalEdges(5).ok());
  EXPECT_EQ(graph->DeactivateEdgesOlderThan(1), 6);
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{5, 3}, {3, 5}, {5, 4}, {4, 5}}));
}

TEST_P(KeyframeGraphTest, KeepsAllInactiveMeasurementsOverALongSequence) {
  KeyframeGraphOptions options = Options();
  options.window_size = 4;
  auto graph = KeyframeGraph::Create(options);
  ASSERT_TRUE(graph.ok());
  int64_t moved = 0;
  for (int64_t k = 0; k < 40; ++k) {
    ASSERT_TRUE(graph->AddTemporalEdges(k).ok());
    SetIdentifyingMeasurements(*graph);
    moved += graph->DeactivateOutsideWindow(k + 1);
  }
  EXPECT_EQ(graph->num_inactive(), moved);
  EXPECT_EQ(graph->num_active() + graph->num_inactive(), 2 + 4 * 38);
  ExpectIdentifyingMeasurements(graph->inactive());
  ExpectIdentifyingMeasurements(graph->active());
}

TEST_P(KeyframeGraphTest, RemoveKeyframeDropsItsEdgesAndReindexes) {
  auto graph = KeyframeGraph::Create(Options());
  ASSERT_TRUE(graph.ok());
  ASSERT_TRUE(graph->AddEdges({0, 1, 2, 3, 4}, {1, 2, 3, 1, 0}).ok());
  SetIdentifyingMeasurements(*graph);
  ASSERT_EQ(graph->DeactivateEdgesBefore(1), 2);  // (0, 1) and (4, 0) inactive
  ASSERT_TRUE(graph->RemoveKeyframe(1).ok());
  EXPECT_EQ(Edges(graph->active()), EdgeSet({{1, 2}}));    // was (2, 3)
  EXPECT_EQ(Edges(graph->inactive()), EdgeSet({{3, 0}}));  // was (4, 0)
  ExpectIdentifyingMeasurements(graph->active(), 1);
  ExpectIdentifyingMeasurements(graph->inactive(), 1);
  EXPECT_FALSE(graph->RemoveKeyframe(-1).ok());
}

TEST_P(KeyframeGraphTest, SelectsActiveEdgesInWindow) {
  auto graph = KeyframeGraph::Create(Options());
  ASSERT_TRUE(graph.ok());
  for (int64_t k = 0; k < 6; ++k) ASSERT_TRUE(graph->AddTemporalEdges(k).ok());
  SetIdentifyingMeasurements(*graph);
  auto selection = graph->ActiveEdgesInWindow(3, 6);
  ASSERT_TRUE(selection.ok());
  ASSERT_EQ(selection->ii.size(0), 6);
  const torch::Tensor ii = selection->ii.to(torch::kCPU), jj = selection->jj.to(torch::kCPU);
  for (int64_t k = 0; k < 6; ++k) {
    const int64_t i = ii[k].item<int64_t>(), j = jj[k].item<int64_t>();
    EXPECT_TRUE(i >= 3 && j >= 3 && i < 6 && j < 6);
    EXPECT_FLOAT_EQ(selection->targets[k].to(torch::kCPU).mean().item<float>(), 100.0f * i + j);
  }
  EXPECT_FALSE(graph->ActiveEdgesInWindow(4, 2).ok());
}

TEST_P(KeyframeGraphTest, RejectsBadInput) {
  KeyframeGraphOptions bad = Options();
  bad.depth_height = 0;
  EXPECT_FALSE(KeyframeGraph::Create(bad).ok());
  auto graph = KeyframeGraph::Create(Options());
  ASSERT_TRUE(graph.ok());
  EXPECT_FALSE(graph->AddEdges({1}, {1}).ok());
  EXPECT_FALSE(graph->AddEdges({1, 2}, {0}).ok());
  EXPECT_FALSE(graph->AddEdges({-1}, {0}).ok());
  ASSERT_TRUE(graph->AddTemporalEdges(1).ok());
  EXPECT_FALSE(graph->UpdateMeasurements(torch::zeros({1, kH, kW, 2}), torch::zeros({1, kH, kW, 2})).ok());
  EXPECT_FALSE(graph->AddProximityEdges(0, 0, torch::zeros({3}, torch::kFloat32)).ok());
  EXPECT_EQ(graph->active().age, std::vector<int64_t>({0, 0}));
}

INSTANTIATE_TEST_SUITE_P(Devices, KeyframeGraphTest, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? "Cuda" : "Cpu";
                         });

}  // namespace
}  // namespace hislam
