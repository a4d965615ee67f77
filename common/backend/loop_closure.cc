#include "common/backend/loop_closure.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {

absl::Status LoopClosureOptions::Validate() const {
  if (absl::Status s = detection.Validate(); !s.ok()) return s;
  if (absl::Status s = verification.Validate(); !s.ok()) return s;
  if (absl::Status s = pgba.Validate(); !s.ok()) return s;
  if (unsettled_keyframes < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("LoopClosureOptions.unsettled_keyframes must be >= 0, got %d", unsettled_keyframes));
  }
  if (min_new_loops < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("LoopClosureOptions.min_new_loops must be >= 1, got %d", min_new_loops));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<LoopClosure>> LoopClosure::Create(const LoopClosureOptions& options,
                                                                 std::unique_ptr<DenseMatcher> matcher) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (matcher == nullptr) return absl::InvalidArgumentError("LoopClosure: matcher is null");
  return std::unique_ptr<LoopClosure>(new LoopClosure(options, std::move(matcher)));
}

absl::StatusOr<LoopClosureOutput> LoopClosure::Process(const FrontendSnapshot& snapshot, bool final) {
  const int64_t n = static_cast<int64_t>(snapshot.ids.size());
  if (!snapshot.camera_from_world.defined() || snapshot.camera_from_world.size(0) != n ||
      !snapshot.inverse_depths.defined() || snapshot.inverse_depths.size(0) != n ||
      static_cast<int64_t>(snapshot.features.size()) != n) {
    return absl::InvalidArgumentError(
        "LoopClosure::Process: snapshot members disagree on the keyframe count");
  }
  LoopClosureOutput output;
  try {
    const at::NoGradGuard no_grad;
    if (absl::Status s = Search(snapshot, final, &output); !s.ok()) return s;
    if (absl::Status s = Correct(snapshot, &output); !s.ok()) return s;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("LoopClosure::Process: ", e.what_without_backtrace()));
  }
  return output;
}

absl::Status LoopClosure::Search(const FrontendSnapshot& snapshot, bool final, LoopClosureOutput* output) {
  const int64_t n = static_cast<int64_t>(snapshot.ids.size());
  const int64_t searchable = final ? n : n - options_.unsettled_keyframes;
  if (searchable <= 0) return absl::OkStatus();
  std::map<int64_t, int64_t> index_of;
  for (int64_t k = 0; k < n; ++k) index_of[snapshot.ids[k]] = k;
  // Pairs already closed, as snapshot indices (suppression of candidates next to them).
  std::vector<std::pair<int64_t, int64_t>> closed;
  for (const StoredLoop& loop : loops_) {
    auto q = index_of.find(loop.event.query_id), m = index_of.find(loop.event.match_id);
    if (q != index_of.end() && m != index_of.end()) closed.push_back({q->second, m->second});
  }
  const torch::Tensor intrinsics = snapshot.intrinsics8.view({1, 4}).expand({n, 4});
  std::vector<LoopCandidate> candidates;
  const int64_t radius = options_.detection.suppression_radius;
  for (int64_t q = 0; q < searchable; ++q) {
    if (snapshot.ids[q] <= last_searched_id_) continue;
    ++output->queries;
    absl::StatusOr<std::vector<LoopCandidate>> found = FindLoopCandidates(
        snapshot.camera_from_world, snapshot.inverse_depths, intrinsics, q, options_.detection);
    if (!found.ok()) return found.status();
    for (const LoopCandidate& c : *found) {
      const bool suppressed = std::any_of(closed.begin(), closed.end(), [&](const auto& pair) {
        return std::abs(pair.first - c.query) <= radius && std::abs(pair.second - c.match) <= radius;
      });
      if (suppressed) continue;
      candidates.push_back(c);
      closed.push_back({c.query, c.match});  // suppresses its neighbours among later queries too
    }
  }
  last_searched_id_ = std::max(last_searched_id_, snapshot.ids[searchable - 1]);
  output->candidates = static_cast<int64_t>(candidates.size());
  if (candidates.empty()) return absl::OkStatus();
  std::vector<const FrameFeatures*> features;
  for (const FrameFeatures& f : snapshot.features) features.push_back(&f);
  absl::StatusOr<std::vector<VerifiedLoop>> verified =
      VerifyLoopCandidates(*matcher_, features, snapshot.camera_from_world, snapshot.inverse_depths,
                           snapshot.intrinsics8, candidates, options_.verification);
  if (!verified.ok()) return verified.status();
  for (const VerifiedLoop& v : *verified) {
    if (!v.accepted) continue;
    StoredLoop loop;
    loop.event.query_id = snapshot.ids[v.candidate.query];
    loop.event.match_id = snapshot.ids[v.candidate.match];
    loop.event.query_timestamp_ns = snapshot.timestamps_ns[v.candidate.query];
    loop.event.match_timestamp_ns = snapshot.timestamps_ns[v.candidate.match];
    loop.event.flow_distance = v.candidate.flow_distance;
    loop.event.rotation_deg = v.candidate.rotation_deg;
    loop.event.forward_mean_weight = v.forward_mean_weight;
    loop.event.backward_mean_weight = v.backward_mean_weight;
    loop.forward_targets = v.forward.targets.clone();
    loop.forward_weights = v.forward.weights.clone();
    loop.backward_targets = v.backward.targets.clone();
    loop.backward_weights = v.backward.weights.clone();
    output->accepted.push_back(loop.event);
    loops_.push_back(std::move(loop));
    ++new_loops_;
  }
  if (new_loops_ >= options_.min_new_loops) pgba_due_ = true;
  return absl::OkStatus();
}

absl::Status LoopClosure::Correct(const FrontendSnapshot& snapshot, LoopClosureOutput* output) {
  if (!pgba_due_ || snapshot.edge_ii.empty()) return absl::OkStatus();
  const int64_t n = static_cast<int64_t>(snapshot.ids.size());
  std::map<int64_t, int64_t> index_of;
  for (int64_t k = 0; k < n; ++k) index_of[snapshot.ids[k]] = k;
  PgbaProblem problem;
  problem.camera_from_world = snapshot.camera_from_world;
  problem.inverse_depths = snapshot.inverse_depths;
  problem.intrinsics = snapshot.intrinsics8;
  std::vector<torch::Tensor> targets, weights;
  for (const StoredLoop& loop : loops_) {
    auto q = index_of.find(loop.event.query_id), m = index_of.find(loop.event.match_id);
    if (q == index_of.end() || m == index_of.end()) continue;  // a keyframe was removed since
    problem.loop_edges.ii.insert(problem.loop_edges.ii.end(), {q->second, m->second});
    problem.loop_edges.jj.insert(problem.loop_edges.jj.end(), {m->second, q->second});
    targets.insert(targets.end(), {loop.forward_targets, loop.backward_targets});
    weights.insert(weights.end(), {loop.forward_weights, loop.backward_weights});
  }
  pgba_due_ = false;
  new_loops_ = 0;
  if (targets.empty()) return absl::OkStatus();
  const auto float_options = snapshot.inverse_depths.options();
  problem.loop_edges.targets = torch::stack(targets).to(float_options);
  problem.loop_edges.weights = torch::stack(weights).to(float_options);
  problem.factor_edges.ii = snapshot.edge_ii;
  problem.factor_edges.jj = snapshot.edge_jj;
  problem.factor_edges.targets = snapshot.edge_targets.to(float_options);
  problem.factor_edges.weights = snapshot.edge_weights.to(float_options);
  absl::StatusOr<PgbaResult> result = RunPgba(problem, options_.pgba);
  if (absl::IsFailedPrecondition(result.status())) return absl::OkStatus();  // no usable loop edge
  if (!result.ok()) return result.status();

  absl::StatusOr<std::vector<Se3d>> old_camera_from_world = lie::Se3FromTensor(snapshot.camera_from_world);
  if (!old_camera_from_world.ok()) return old_camera_from_world.status();
  PgbaEvent event;
  event.num_keyframes = n;
  event.num_loop_edges = result->num_loop_edges;
  event.num_factors = result->num_factors;
  event.num_failed_factors = result->num_failed_factors;
  event.reprojection_cost_before = result->reprojection_cost_before;
  event.reprojection_cost_after = result->reprojection_cost_after;
  event.factor_cost_before = result->factor_cost_before;
  event.factor_cost_after = result->factor_cost_after;
  event.iterations = result->solver.iterations;
  event.seconds = result->seconds;
  event.factor_seconds = result->factor_seconds;
  event.snapshot_correction_version = snapshot.correction_version;
  for (int64_t k = 0; k < n; ++k) {
    const Sim3d correction =
        result->world_from_camera[k] * Sim3d((*old_camera_from_world)[k].Inverse()).Inverse();
    event.max_scale_correction = std::max(event.max_scale_correction, std::abs(std::log(correction.scale())));
    output->correction_ids.push_back(snapshot.ids[k]);
    output->corrections.push_back(correction);
  }
  output->pgba = event;
  return absl::OkStatus();
}

}  // namespace hislam
