#include "common/tracking/keyframe_graph.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

torch::Tensor IndexTensor(const std::vector<int64_t>& values, const torch::Device& device) {
  torch::Tensor host = torch::empty({static_cast<int64_t>(values.size())}, torch::kInt64);
  std::copy(values.begin(), values.end(), host.data_ptr<int64_t>());
  return host.to(device, /*non_blocking=*/true);  // no wait for queued GPU work
}

std::vector<int64_t> Pick(const std::vector<int64_t>& values, const std::vector<int64_t>& rows) {
  std::vector<int64_t> out;
  out.reserve(rows.size());
  for (int64_t r : rows) out.push_back(values[r]);
  return out;
}

// Rows `rows` of edges as a new edge set.
KeyframeEdges Subset(const KeyframeEdges& edges, const std::vector<int64_t>& rows,
                     const torch::Device& device) {
  KeyframeEdges out;
  out.ii = Pick(edges.ii, rows);
  out.jj = Pick(edges.jj, rows);
  out.age = Pick(edges.age, rows);
  const torch::Tensor index = IndexTensor(rows, device);
  out.targets = edges.targets.index_select(0, index);
  out.weights = edges.weights.index_select(0, index);
  return out;
}

void AppendEdges(KeyframeEdges& to, const KeyframeEdges& from) {
  to.ii.insert(to.ii.end(), from.ii.begin(), from.ii.end());
  to.jj.insert(to.jj.end(), from.jj.begin(), from.jj.end());
  to.age.insert(to.age.end(), from.age.begin(), from.age.end());
  to.targets = torch::cat({to.targets, from.targets});
  to.weights = torch::cat({to.weights, from.weights});
}

}  // namespace

absl::Status KeyframeGraphOptions::Validate() const {
  if (temporal_radius < 1) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::temporal_radius must be >= 1");
  }
  if (!(proximity_threshold >= 0.0)) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::proximity_threshold must be >= 0");
  }
  if (nms_radius < 0) return absl::InvalidArgumentError("KeyframeGraphOptions::nms_radius must be >= 0");
  if (max_proximity_index_gap < 0) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::max_proximity_index_gap must be >= 0 (0 = any)");
  }
  if (max_factors < 0) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::max_factors must be >= 0 (0 = no cap)");
  }
  if (window_size < 2) return absl::InvalidArgumentError("KeyframeGraphOptions::window_size must be >= 2");
  if (dtype != torch::kFloat32 && dtype != torch::kFloat64) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::dtype must be float32 or float64");
  }
  if (depth_height <= 0 || depth_width <= 0) {
    return absl::InvalidArgumentError("KeyframeGraphOptions::depth_height/depth_width must be set (> 0)");
  }
  return absl::OkStatus();
}

absl::StatusOr<KeyframeGraph> KeyframeGraph::Create(const KeyframeGraphOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  KeyframeGraph graph;
  graph.options_ = options;
  try {
    const auto real = torch::TensorOptions().device(options.device).dtype(options.dtype);
    for (KeyframeEdges* edges : {&graph.active_, &graph.inactive_}) {
      edges->targets = torch::zeros({0, options.depth_height, options.depth_width, 2}, real);
      edges->weights = torch::zeros({0, options.depth_height, options.depth_width, 2}, real);
    }
    graph.inactive_targets_storage_ = graph.inactive_.targets;
    graph.inactive_weights_storage_ = graph.inactive_.weights;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("KeyframeGraph: ", e.what_without_backtrace()));
  }
  return graph;
}

torch::Tensor KeyframeGraph::ActiveIi() const { return IndexTensor(active_.ii, options_.device); }
torch::Tensor KeyframeGraph::ActiveJj() const { return IndexTensor(active_.jj, options_.device); }

bool KeyframeGraph::HasActiveEdge(int64_t i, int64_t j) const {
  for (int64_t e = 0; e < active_.size(); ++e) {
    if (active_.ii[e] == i && active_.jj[e] == j) return true;
  }
  return false;
}

absl::StatusOr<int64_t> KeyframeGraph::AddEdges(const std::vector<int64_t>& ii,
                                                const std::vector<int64_t>& jj) {
  if (ii.size() != jj.size()) {
    return absl::InvalidArgumentError("KeyframeGraph::AddEdges: ii and jj differ in length");
  }
  KeyframeEdges added;
  for (size_t k = 0; k < ii.size(); ++k) {
    if (ii[k] < 0 || jj[k] < 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "KeyframeGraph::AddEdges: negative keyframe index in edge (", ii[k], ", ", jj[k], ")"));
    }
    if (ii[k] == jj[k]) {
      return absl::InvalidArgumentError(
          absl::StrCat("KeyframeGraph::AddEdges: self-edge (", ii[k], ", ", jj[k], ")"));
    }
  }
  for (size_t k = 0; k < ii.size(); ++k) {
    bool duplicate = HasActiveEdge(ii[k], jj[k]);
    for (size_t m = 0; m < added.ii.size() && !duplicate; ++m) {
      duplicate = added.ii[m] == ii[k] && added.jj[m] == jj[k];
    }
    if (duplicate) continue;
    added.ii.push_back(ii[k]);
    added.jj.push_back(jj[k]);
    added.age.push_back(0);
  }
  const int64_t n = added.size();
  if (n == 0) return 0;
  try {
    const auto real = torch::TensorOptions().device(options_.device).dtype(options_.dtype);
    added.targets = torch::zeros({n, options_.depth_height, options_.depth_width, 2}, real);
    added.weights = torch::zeros({n, options_.depth_height, options_.depth_width, 2}, real);
    AppendEdges(active_, added);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("KeyframeGraph::AddEdges: ", e.what_without_backtrace()));
  }
  for (int64_t k = 0; k < n; ++k) active_serial_.push_back(next_serial_++);
  return n;
}

absl::StatusOr<int64_t> KeyframeGraph::AddTemporalEdges(int64_t new_keyframe) {
  if (new_keyframe < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("KeyframeGraph::AddTemporalEdges: negative index ", new_keyframe));
  }
  std::vector<int64_t> ii, jj;
  for (int64_t j = std::max<int64_t>(0, new_keyframe - options_.temporal_radius); j < new_keyframe; ++j) {
    ii.push_back(new_keyframe);
    jj.push_back(j);
    ii.push_back(j);
    jj.push_back(new_keyframe);
  }
  return AddEdges(ii, jj);
}

absl::StatusOr<int64_t> KeyframeGraph::AddProximityEdges(int64_t source_begin, int64_t target_begin,
                                                         const torch::Tensor& distance) {
  if (source_begin < 0 || target_begin < 0) {
    return absl::InvalidArgumentError("KeyframeGraph::AddProximityEdges: negative begin index");
  }
  if (!distance.defined() || distance.dim() != 2 ||
      (distance.scalar_type() != torch::kFloat32 && distance.scalar_type() != torch::kFloat64)) {
    return absl::InvalidArgumentError(
        "KeyframeGraph::AddProximityEdges: distance must be a floating [Ni, Nj] tensor");
  }
  torch::Tensor host;
  try {
    host = distance.to(torch::kCPU, torch::kFloat64).contiguous();
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("KeyframeGraph::AddProximityEdges: ", e.what_without_backtrace()));
  }
  const int64_t ni = host.size(0), nj = host.size(1);
  const double* d = host.data_ptr<double>();

  // Candidates beyond the temporal band, below the threshold, sorted by distance (ties: newer pairs first,
  // deterministic).
  std::vector<std::tuple<double, int64_t, int64_t>> candidates;
  for (int64_t a = 0; a < ni; ++a) {
    const int64_t i = source_begin + a;
    for (int64_t b = 0; b < nj; ++b) {
      const int64_t j = target_begin + b;
      const double value = d[a * nj + b];
      if (j >= i - options_.temporal_radius) continue;
      if (options_.max_proximity_index_gap > 0 && i - j > options_.max_proximity_index_gap) continue;
      if (!std::isfinite(value) || !(value < options_.proximity_threshold)) continue;
      candidates.emplace_back(value, i, j);
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const auto& x, const auto& y) {
    if (std::get<0>(x) != std::get<0>(y)) return std::get<0>(x) < std::get<0>(y);
    if (std::get<1>(x) != std::get<1>(y)) return std::get<1>(x) > std::get<1>(y);
    return std::get<2>(x) > std::get<2>(y);
  });

  // Edges that suppress their neighbourhood: the active ones and those taken here, both directions.
  std::vector<std::pair<int64_t, int64_t>> suppressors;
  for (int64_t e = 0; e < active_.size(); ++e) {
    suppressors.emplace_back(active_.ii[e], active_.jj[e]);
    suppressors.emplace_back(active_.jj[e], active_.ii[e]);
  }
  const int64_t r = options_.nms_radius;
  auto suppressed = [&](int64_t i, int64_t j) {
    for (const auto& [a, b] : suppressors) {
      if (std::abs(i - a) <= r && std::abs(j - b) <= r) return true;
    }
    return false;
  };

  std::vector<int64_t> ii, jj;
  for (const auto& [value, i, j] : candidates) {
    if (options_.max_factors > 0 && static_cast<int64_t>(ii.size()) + 2 > options_.max_factors) break;
    if (suppressed(i, j)) continue;
    ii.push_back(i);
    jj.push_back(j);
    ii.push_back(j);
    jj.push_back(i);
    suppressors.emplace_back(i, j);
    suppressors.emplace_back(j, i);
  }
  ASSIGN_OR_RETURN(const int64_t added, AddEdges(ii, jj));
  EnforceMaxFactors();
  return added;
}

void KeyframeGraph::AppendInactive(const KeyframeEdges& edges) {
  const int64_t old_size = inactive_.size(), added = edges.size();
  const int64_t needed = old_size + added;
  if (needed > inactive_targets_storage_.size(0)) {
    const int64_t capacity = std::max<int64_t>(needed, 2 * inactive_targets_storage_.size(0));
    auto grow = [&](const torch::Tensor& storage) {
      torch::Tensor grown =
          torch::empty({capacity, options_.depth_height, options_.depth_width, 2}, storage.options());
      if (old_size > 0) grown.narrow(0, 0, old_size).copy_(storage.narrow(0, 0, old_size));
      return grown;
    };
    inactive_targets_storage_ = grow(inactive_targets_storage_);
    inactive_weights_storage_ = grow(inactive_weights_storage_);
  }
  inactive_targets_storage_.narrow(0, old_size, added).copy_(edges.targets);
  inactive_weights_storage_.narrow(0, old_size, added).copy_(edges.weights);
  inactive_.ii.insert(inactive_.ii.end(), edges.ii.begin(), edges.ii.end());
  inactive_.jj.insert(inactive_.jj.end(), edges.jj.begin(), edges.jj.end());
  inactive_.age.insert(inactive_.age.end(), edges.age.begin(), edges.age.end());
  inactive_.targets = inactive_targets_storage_.narrow(0, 0, needed);
  inactive_.weights = inactive_weights_storage_.narrow(0, 0, needed);
}

int64_t KeyframeGraph::Deactivate(const std::vector<bool>& keep) {
  std::vector<int64_t> kept, moved;
  for (int64_t e = 0; e < active_.size(); ++e) (keep[e] ? kept : moved).push_back(e);
  if (moved.empty()) return 0;
  AppendInactive(Subset(active_, moved, options_.device));
  std::vector<int64_t> serial = Pick(active_serial_, kept);
  active_ = Subset(active_, kept, options_.device);
  active_serial_ = std::move(serial);
  return static_cast<int64_t>(moved.size());
}

int64_t KeyframeGraph::EnforceMaxFactors() {
  const int64_t n = active_.size();
  if (options_.max_factors == 0 || n <= options_.max_factors) return 0;
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  // Removal priority: oldest first, then edges between older keyframes, then earlier added.
  std::sort(order.begin(), order.end(), [&](int64_t x, int64_t y) {
    if (active_.age[x] != active_.age[y]) return active_.age[x] > active_.age[y];
    const int64_t mx = std::max(active_.ii[x], active_.jj[x]), my = std::max(active_.ii[y], active_.jj[y]);
    if (mx != my) return mx < my;
    return active_serial_[x] < active_serial_[y];
  });
  std::vector<bool> keep(n, true);
  for (int64_t k = 0; k < n - options_.max_factors; ++k) keep[order[k]] = false;
  return Deactivate(keep);
}

absl::Status KeyframeGraph::UpdateMeasurements(const torch::Tensor& targets, const torch::Tensor& weights) {
  const std::vector<int64_t> shape = {active_.size(), options_.depth_height, options_.depth_width, 2};
  for (const torch::Tensor* t : {&targets, &weights}) {
    if (!t->defined() || t->sizes() != at::IntArrayRef(shape) ||
        (t->scalar_type() != torch::kFloat32 && t->scalar_type() != torch::kFloat64)) {
      return absl::InvalidArgumentError(
          absl::StrCat("KeyframeGraph::UpdateMeasurements: targets and weights must be floating [", shape[0],
                       ", ", shape[1], ", ", shape[2], ", 2] (one row per active edge)"));
    }
  }
  try {
    active_.targets = targets.to(options_.device, options_.dtype).clone();
    active_.weights = weights.to(options_.device, options_.dtype).clone();
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("KeyframeGraph::UpdateMeasurements: ", e.what_without_backtrace()));
  }
  for (int64_t& age : active_.age) ++age;
  return absl::OkStatus();
}

int64_t KeyframeGraph::DeactivateEdgesBefore(int64_t first_keyframe) {
  std::vector<bool> keep(active_.size());
  for (int64_t e = 0; e < active_.size(); ++e) {
    keep[e] = active_.ii[e] >= first_keyframe && active_.jj[e] >= first_keyframe;
  }
  return Deactivate(keep);
}

int64_t KeyframeGraph::DeactivateOutsideWindow(int64_t num_keyframes) {
  return DeactivateEdgesBefore(num_keyframes - options_.window_size);
}

int64_t KeyframeGraph::DeactivateEdgesOlderThan(int64_t max_age) {
  std::vector<bool> keep(active_.size());
  for (int64_t e = 0; e < active_.size(); ++e) keep[e] = active_.age[e] <= max_age;
  return Deactivate(keep);
}

absl::Status KeyframeGraph::RemoveKeyframe(int64_t index) {
  if (index < 0) {
    return absl::InvalidArgumentError(absl::StrCat("KeyframeGraph::RemoveKeyframe: negative index ", index));
  }
  try {
    for (KeyframeEdges* edges : {&active_, &inactive_}) {
      std::vector<int64_t> kept;
      for (int64_t e = 0; e < edges->size(); ++e) {
        if (edges->ii[e] != index && edges->jj[e] != index) kept.push_back(e);
      }
      if (edges == &active_) active_serial_ = Pick(active_serial_, kept);
      *edges = Subset(*edges, kept, options_.device);
      for (int64_t& i : edges->ii) i -= i > index ? 1 : 0;
      for (int64_t& j : edges->jj) j -= j > index ? 1 : 0;
    }
    // Subset made new (exactly sized) inactive tensors: they become the storage.
    inactive_targets_storage_ = inactive_.targets;
    inactive_weights_storage_ = inactive_.weights;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("KeyframeGraph::RemoveKeyframe: ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

absl::StatusOr<KeyframeEdgeSelection> KeyframeGraph::EdgesInWindow(const KeyframeEdges& edges, int64_t begin,
                                                                   int64_t end) const {
  if (begin < 0 || end < begin) {
    return absl::InvalidArgumentError(
        absl::StrCat("KeyframeGraph::EdgesInWindow: bad window [", begin, ", ", end, ")"));
  }
  std::vector<int64_t> rows;
  for (int64_t e = 0; e < edges.size(); ++e) {
    if (edges.ii[e] >= begin && edges.ii[e] < end && edges.jj[e] >= begin && edges.jj[e] < end) {
      rows.push_back(e);
    }
  }
  KeyframeEdgeSelection selection;
  try {
    selection.indices = IndexTensor(rows, options_.device);
    selection.ii = IndexTensor(Pick(edges.ii, rows), options_.device);
    selection.jj = IndexTensor(Pick(edges.jj, rows), options_.device);
    selection.targets = edges.targets.index_select(0, selection.indices);
    selection.weights = edges.weights.index_select(0, selection.indices);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("KeyframeGraph::EdgesInWindow: ", e.what_without_backtrace()));
  }
  return selection;
}

absl::StatusOr<KeyframeEdgeSelection> KeyframeGraph::ActiveEdgesInWindow(int64_t begin, int64_t end) const {
  return EdgesInWindow(active_, begin, end);
}

absl::StatusOr<KeyframeEdgeSelection> KeyframeGraph::InactiveEdgesInWindow(int64_t begin, int64_t end) const {
  return EdgesInWindow(inactive_, begin, end);
}

}  // namespace hislam
