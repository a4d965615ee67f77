#include "common/backend/loop_detection.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {

absl::Status LoopDetectionOptions::Validate() const {
  if (!(max_flow_distance > 0.0) || !std::isfinite(max_flow_distance)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopDetectionOptions.max_flow_distance must be finite and > 0, got %g", max_flow_distance));
  }
  if (!(max_rotation_deg > 0.0 && max_rotation_deg <= 180.0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopDetectionOptions.max_rotation_deg must be in (0, 180], got %g", max_rotation_deg));
  }
  if (min_index_gap < 1 || min_keyframes < 0 || max_candidates < 1 || suppression_radius < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopDetectionOptions: need min_index_gap >= 1 (%d), min_keyframes >= 0 (%d), max_candidates >= 1 "
        "(%d), suppression_radius >= 0 (%d)",
        min_index_gap, min_keyframes, max_candidates, suppression_radius));
  }
  return distance.Validate();
}

absl::StatusOr<std::vector<LoopCandidate>> FindLoopCandidates(const torch::Tensor& camera_from_world,
                                                              const torch::Tensor& inverse_depths,
                                                              const torch::Tensor& intrinsics, int64_t query,
                                                              const LoopDetectionOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!camera_from_world.defined() || camera_from_world.dim() != 2 || camera_from_world.size(1) != 7) {
    return absl::InvalidArgumentError("FindLoopCandidates: camera_from_world must be [N, 7]");
  }
  const int64_t n = camera_from_world.size(0);
  if (query < 0 || query >= n) {
    return absl::InvalidArgumentError(
        absl::StrFormat("FindLoopCandidates: query %d is not in [0, %d)", query, n));
  }
  std::vector<LoopCandidate> candidates;
  const int64_t last_older = query - options.min_index_gap;  // candidates are [0, last_older]
  if (n < options.min_keyframes || last_older < 0) return candidates;
  try {
    // Orientation criterion first: it is cheap and prunes the flow computation.
    const torch::Tensor older = at::arange(last_older + 1, camera_from_world.options().dtype(torch::kInt64));
    const torch::Tensor q = camera_from_world.narrow(1, 3, 4);
    const torch::Tensor relative =
        lie::So3Compose(q.index_select(0, older), lie::So3Inverse(q[query].unsqueeze(0)));
    const torch::Tensor angle_deg = lie::So3Log(relative).norm(2, -1) * (180.0 / M_PI);
    const torch::Tensor facing = angle_deg < options.max_rotation_deg;
    const torch::Tensor jj = older.masked_select(facing);
    if (jj.numel() == 0) return candidates;
    const torch::Tensor ii = at::full_like(jj, query);
    absl::StatusOr<torch::Tensor> distance =
        FrameDistance(camera_from_world, inverse_depths, intrinsics, ii, jj, options.distance);
    if (!distance.ok()) return distance.status();
    const torch::Tensor d = distance->to(torch::kCPU, torch::kFloat64).contiguous();
    const torch::Tensor j_cpu = jj.to(torch::kCPU).contiguous();
    const torch::Tensor a_cpu = angle_deg.masked_select(facing).to(torch::kCPU, torch::kFloat64).contiguous();
    std::vector<LoopCandidate> passing;
    for (int64_t k = 0; k < d.numel(); ++k) {
      const double value = d.data_ptr<double>()[k];
      if (std::isfinite(value) && value < options.max_flow_distance) {
        passing.push_back({query, j_cpu.data_ptr<int64_t>()[k], value, a_cpu.data_ptr<double>()[k]});
      }
    }
    std::sort(passing.begin(), passing.end(), [](const LoopCandidate& a, const LoopCandidate& b) {
      return a.flow_distance < b.flow_distance || (a.flow_distance == b.flow_distance && a.match < b.match);
    });
    for (const LoopCandidate& c : passing) {
      if (static_cast<int64_t>(candidates.size()) >= options.max_candidates) break;
      const bool suppressed =
          std::any_of(candidates.begin(), candidates.end(), [&](const LoopCandidate& kept) {
            return std::abs(kept.match - c.match) <= options.suppression_radius;
          });
      if (!suppressed) candidates.push_back(c);
    }
    return candidates;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("FindLoopCandidates: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
