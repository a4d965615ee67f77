#include "common/pipeline/backend_session.h"

#include <c10/util/Exception.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "common/backend/loop_closure.h"
#include "common/camera/image_tensor.h"
#include "common/core/status_macros.h"
#include "common/pipeline/slam_config.h"
#include "common/tracking/correlation_matcher.h"

namespace hislam {

struct BackendSession::State {
  CameraCalibration calibration;
  torch::Device device = torch::kCPU;
  std::unique_ptr<DenseMatcher> matcher;  // features of new keyframes (the loop closure has its own)
  std::unique_ptr<LoopClosure> closure;
  std::map<int64_t, FrameFeatures> features;
  std::set<int64_t> known_ids;
};

BackendSession::BackendSession(std::unique_ptr<State> state) : state_(std::move(state)) {}
BackendSession::~BackendSession() = default;

absl::StatusOr<std::unique_ptr<BackendSession>> BackendSession::Create(const BackendSessionOptions& options,
                                                                       const CameraCalibration& calibration) {
  SlamConfig config;
  for (const std::string& path : options.config_paths) RETURN_IF_ERROR(LoadConfig(path, &config));
  if (!options.config_overrides.empty()) {
    RETURN_IF_ERROR(LoadConfigText(options.config_overrides, "session config", &config));
  }
  RETURN_IF_ERROR(config.loops.Validate());
  RETURN_IF_ERROR(calibration.Validate());
  auto state = std::make_unique<State>();
  state->calibration = calibration;
  ASSIGN_OR_RETURN(state->device, ParseDevice(options.device));
  ASSIGN_OR_RETURN(state->matcher, CorrelationMatcher::Create(config.frontend.matcher));
  ASSIGN_OR_RETURN(std::unique_ptr<DenseMatcher> matcher,
                   CorrelationMatcher::Create(config.frontend.matcher));
  ASSIGN_OR_RETURN(state->closure, LoopClosure::Create(config.loops, std::move(matcher)));
  return std::unique_ptr<BackendSession>(new BackendSession(std::move(state)));
}

const std::set<int64_t>& BackendSession::known_ids() const { return state_->known_ids; }
int64_t BackendSession::num_loop_pairs() const { return state_->closure->num_loop_pairs(); }

absl::StatusOr<BackendOutput> BackendSession::Process(const BackendSnapshot& snapshot) {
  State& s = *state_;
  const int64_t n = static_cast<int64_t>(snapshot.ids.size());
  const int64_t h = snapshot.depth_height, w = snapshot.depth_width;
  if (h * 8 != s.calibration.height || w * 8 != s.calibration.width) {
    return absl::InvalidArgumentError(absl::StrCat("snapshot depth grid ", w, "x", h, ", expected ",
                                                   s.calibration.width / 8, "x", s.calibration.height / 8));
  }
  if (static_cast<int64_t>(snapshot.timestamps_ns.size()) != n ||
      static_cast<int64_t>(snapshot.camera_from_world.size()) != n * 7 ||
      static_cast<int64_t>(snapshot.inverse_depths.size()) != n * h * w) {
    return absl::InvalidArgumentError("snapshot arrays disagree on the keyframe count");
  }
  const int64_t e = static_cast<int64_t>(snapshot.edge_ii.size());
  if (snapshot.with_edges && (static_cast<int64_t>(snapshot.edge_jj.size()) != e ||
                              static_cast<int64_t>(snapshot.edge_targets.size()) != e * h * w * 2 ||
                              static_cast<int64_t>(snapshot.edge_weights.size()) != e * h * w * 2)) {
    return absl::InvalidArgumentError("snapshot edge arrays disagree on the edge count");
  }
  for (int64_t k = 0; k < e; ++k) {
    if (snapshot.edge_ii[k] < 0 || snapshot.edge_ii[k] >= n || snapshot.edge_jj[k] < 0 ||
        snapshot.edge_jj[k] >= n) {
      return absl::InvalidArgumentError("snapshot edge index outside the keyframes");
    }
  }
  for (const float v : snapshot.camera_from_world)
    if (!std::isfinite(v)) return absl::InvalidArgumentError("snapshot pose not finite");
  for (const float v : snapshot.inverse_depths)
    if (!std::isfinite(v) || v < 0.0f)
      return absl::InvalidArgumentError("snapshot inverse depth not finite and >= 0");
  for (const auto& [id, image] : snapshot.images) {
    if (image.width != s.calibration.width || image.height != s.calibration.height) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframe ", id, ": image of ", image.width, "x", image.height));
    }
  }
  for (const int64_t id : snapshot.ids) {
    if (s.features.count(id) == 0 && snapshot.images.count(id) == 0) {
      return absl::InvalidArgumentError(absl::StrCat("keyframe ", id, ": its image was never sent"));
    }
  }
  try {
    const at::NoGradGuard no_grad;
    for (const auto& [id, image] : snapshot.images) {
      if (s.features.count(id) > 0) continue;
      ASSIGN_OR_RETURN(FrameFeatures features, s.matcher->ComputeFeatures(RgbImageToTensor(image, s.device)));
      s.features.emplace(id, std::move(features));
      s.known_ids.insert(id);
    }
    // Keyframes the frontend dropped never come back.
    const std::set<int64_t> current(snapshot.ids.begin(), snapshot.ids.end());
    for (auto it = s.features.begin(); it != s.features.end();) {
      if (current.count(it->first) == 0) {
        s.known_ids.erase(it->first);
        it = s.features.erase(it);
      } else {
        ++it;
      }
    }
    const auto real = torch::TensorOptions().dtype(torch::kFloat32);
    auto tensor = [&](const std::vector<float>& values, std::vector<int64_t> shape) {
      return torch::from_blob(const_cast<float*>(values.data()), shape, real).clone().to(s.device);
    };
    FrontendSnapshot frontend;
    frontend.correction_version = snapshot.correction_version;
    frontend.ids = snapshot.ids;
    frontend.timestamps_ns = snapshot.timestamps_ns;
    frontend.camera_from_world = tensor(snapshot.camera_from_world, {n, 7});
    frontend.inverse_depths = tensor(snapshot.inverse_depths, {n, h, w});
    frontend.intrinsics8 =
        torch::tensor(std::vector<float>(snapshot.intrinsics8.begin(), snapshot.intrinsics8.end()), real)
            .to(s.device);
    for (const int64_t id : snapshot.ids) frontend.features.push_back(s.features.at(id));
    if (snapshot.with_edges && e > 0) {
      frontend.edge_ii = snapshot.edge_ii;
      frontend.edge_jj = snapshot.edge_jj;
      frontend.edge_targets = tensor(snapshot.edge_targets, {e, h, w, 2});
      frontend.edge_weights = tensor(snapshot.edge_weights, {e, h, w, 2});
    }
    ASSIGN_OR_RETURN(LoopClosureOutput result, s.closure->Process(frontend, snapshot.final));
    BackendOutput output;
    output.queries = result.queries;
    output.candidates = result.candidates;
    for (const LoopEvent& loop : result.accepted) {
      output.accepted.push_back({loop.query_id, loop.match_id, loop.flow_distance, loop.rotation_deg,
                                 loop.forward_mean_weight, loop.backward_mean_weight});
    }
    if (result.pgba.has_value()) {
      const PgbaEvent& p = *result.pgba;
      output.pgba =
          BackendPgba{p.num_keyframes,           p.num_loop_edges, p.num_factors, p.reprojection_cost_before,
                      p.reprojection_cost_after, p.iterations,     p.seconds};
      output.snapshot_correction_version = p.snapshot_correction_version;
    }
    output.correction_ids = std::move(result.correction_ids);
    output.corrections = std::move(result.corrections);
    output.wants_edges = s.closure->wants_edges();
    return output;
  } catch (const c10::Error& error) {
    return absl::InternalError(absl::StrCat("BackendSession::Process: ", error.what_without_backtrace()));
  }
}

}  // namespace hislam
