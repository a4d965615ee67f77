#include "common/pipeline/tracker_session.h"

#include <ATen/record_function.h>
#include <c10/util/Exception.h>

#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/backend/loop_closure_worker.h"
#include "common/camera/distortion.h"
#include "common/camera/image_resize.h"
#include "common/core/status_macros.h"
#include "common/core/timer.h"
#include "common/pipeline/session_stream.h"
#include "common/pipeline/slam_config.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/frontend.h"

namespace hislam {

struct TrackerSession::State {
  SlamConfig config;
  CameraCalibration input_calibration;
  CameraCalibration tracking_calibration;
  std::optional<UndistortionMap> undistortion;
  ResizeGeometry geometry;
  std::shared_ptr<PriorModel> prior_model;
  std::unique_ptr<Frontend> frontend;
  std::unique_ptr<LoopClosureWorker> loop_worker;
  bool refine = true;
  bool external_loop_closure = false;
  bool finished = false;
  // Frames kept for the trajectory filler (tracking resolution).
  std::vector<std::pair<int64_t, RgbImage>> frames;
  RgbImage last_image;
  std::vector<MapUpdate> map_updates;
  TrackerSessionStats stats;
  std::optional<c10::Stream> stream;  // TrackerSessionOptions::high_priority_cuda_stream (none off CUDA)

  // Makes the session's stream current while the returned guard lives (nothing without one).
  std::optional<c10::StreamGuard> UseStream() const { return UseSessionStream(stream); }

  // The prior model's answer for `image` (at the tracking resolution), fetched by the frontend only if the
  // frame becomes a keyframe, within the Track / Finish call (so the reference stays valid).
  PriorSource Priors(const RgbImage& image) const {
    if (prior_model == nullptr) return nullptr;
    return [model = prior_model, &image]() -> absl::StatusOr<MonocularPriors> {
      absl::StatusOr<MonocularPriors> priors = model->Predict(image);
      if (!priors.ok())
        return absl::Status(priors.status().code(), absl::StrCat("priors: ", priors.status().message()));
      return priors;
    };
  }

  absl::StatusOr<RgbImage> Prepare(const RgbImage& image) const {
    if (!undistortion) return ApplyResize(image, geometry);
    ASSIGN_OR_RETURN(RgbImage undistorted, RemapRgbBilinear(image, *undistortion));
    return ApplyResize(undistorted, geometry);
  }

  absl::Status QueueMapUpdate(MapUpdate::Kind kind) {
    if (frontend->state() != TrackingState::kTracking) return absl::OkStatus();
    RECORD_USER_SCOPE("hislam.tracker.map_update");
    MapUpdate update;
    update.kind = kind;
    ASSIGN_OR_RETURN(update.states, frontend->buffer().ToKeyframeStates());
    // A newer full state supersedes a queued keyframe update that nobody took yet (a global update is kept:
    // it tells the mapper that poses jumped).
    if (kind == MapUpdate::Kind::kKeyframes && !map_updates.empty() &&
        map_updates.back().kind == MapUpdate::Kind::kKeyframes) {
      map_updates.back() = std::move(update);
    } else {
      map_updates.push_back(std::move(update));
    }
    return absl::OkStatus();
  }

  // A loop-closure result, from the in-process worker or the backend service: its loops are counted; after a
  // PGBA (pgba_seconds set) the corrections go to the frontend and the map gets a global update.
  // snapshot_version: the frontend's correction_version when the PGBA's snapshot was taken; a stale
  // correction is dropped and counted (Frontend::ApplyWorldCorrectionsIfCurrent).
  absl::Status ApplyLoopResult(size_t loops, std::optional<double> pgba_seconds, int64_t snapshot_version,
                               const std::vector<int64_t>& ids, const std::vector<Sim3d>& corrections) {
    stats.loops_accepted += static_cast<int64_t>(loops);
    if (!pgba_seconds.has_value()) return absl::OkStatus();
    ASSIGN_OR_RETURN(const bool applied,
                     frontend->ApplyWorldCorrectionsIfCurrent(snapshot_version, ids, corrections));
    if (!applied) {
      ++stats.stale_corrections;
      return absl::OkStatus();
    }
    ++stats.pgba_runs;
    stats.pgba_seconds += *pgba_seconds;
    return QueueMapUpdate(MapUpdate::Kind::kGlobalUpdate);
  }

  absl::Status HandleLoopOutput(const absl::StatusOr<LoopClosureOutput>& output) {
    if (!output.ok()) return output.status();
    return ApplyLoopResult(
        output->accepted.size(),
        output->pgba.has_value() ? std::optional<double>(output->pgba->seconds) : std::nullopt,
        output->pgba.has_value() ? output->pgba->snapshot_correction_version : 0, output->correction_ids,
        output->corrections);
  }

  LoopOutputHandler Handler() {
    return [this](const absl::StatusOr<LoopClosureOutput>& output) { return HandleLoopOutput(output); };
  }

  absl::Status AfterFrame(bool is_keyframe) {
    if (loop_worker == nullptr) return absl::OkStatus();
    for (const auto& output : loop_worker->OnFrame()) RETURN_IF_ERROR(HandleLoopOutput(output));
    if (!is_keyframe) return absl::OkStatus();
    RETURN_IF_ERROR(LoopClosureAfterKeyframe(*frontend, loop_worker.get(), Handler()));
    stats.loop_wait_seconds = loop_worker->waited_seconds();
    return absl::OkStatus();
  }

  absl::Status FinishLoopClosure() {
    if (loop_worker == nullptr) return absl::OkStatus();
    return hislam::FinishLoopClosure(*frontend, loop_worker.get(), Handler());
  }
};

namespace {

bool SameModelInputs(const PriorModelOptions& a, const PriorModelOptions& b) {
  return a.input_width == b.input_width && a.input_height == b.input_height && a.mean == b.mean &&
         a.stddev == b.stddev && a.inverse_depth_output == b.inverse_depth_output &&
         a.normals_in_unit_interval == b.normals_in_unit_interval;
}

}  // namespace

absl::StatusOr<std::shared_ptr<PriorModel>> LoadSessionPriorModel(
    const std::string& path, const std::vector<std::string>& config_paths, const std::string& device) {
  SlamConfig config;
  for (const std::string& config_path : config_paths) RETURN_IF_ERROR(LoadConfig(config_path, &config));
  ASSIGN_OR_RETURN(config.prior_model.device, ParseDevice(device));
  try {
    ASSIGN_OR_RETURN(std::unique_ptr<PriorModel> model, PriorModel::Load(path, config.prior_model));
    return std::shared_ptr<PriorModel>(std::move(model));
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("prior model ", path, ": ", e.what_without_backtrace()));
  }
}

TrackerSession::TrackerSession(std::unique_ptr<State> state) : state_(std::move(state)) {}
TrackerSession::~TrackerSession() = default;

absl::StatusOr<std::unique_ptr<TrackerSession>> TrackerSession::Create(
    const TrackerSessionOptions& options, const CameraCalibration& input_calibration) {
  auto state = std::make_unique<State>();
  SlamConfig& config = state->config;
  for (const std::string& path : options.config_paths) RETURN_IF_ERROR(LoadConfig(path, &config));
  if (!options.config_overrides.empty()) {
    const PriorModelOptions server_prior_model = config.prior_model;
    RETURN_IF_ERROR(LoadConfigText(options.config_overrides, "session config", &config));
    // The prior network is loaded once for all of a service's sessions with the server's prior_model_*
    // keys (LoadSessionPriorModel); a session's own values would be silently ignored, so they are refused.
    if (!SameModelInputs(server_prior_model, config.prior_model)) {
      return absl::InvalidArgumentError(
          "session config: prior_model_* keys belong to the server's prior network (its --prior-model and "
          "YAML); a session cannot change them");
    }
  }
  if (options.loop_closure.has_value()) config.loop_closure = *options.loop_closure;
  ApplyLoopClosureSetting(&config);
  if (config.loop_closure) RETURN_IF_ERROR(config.loops.Validate());
  ASSIGN_OR_RETURN(config.frontend.device, ParseDevice(options.device));
  RETURN_IF_ERROR(input_calibration.Validate());
  state->input_calibration = input_calibration;
  state->refine = options.refine;
  state->prior_model = options.prior_model;

  CameraCalibration undistorted = input_calibration;
  if (!input_calibration.distortion.IsZero()) {
    ASSIGN_OR_RETURN(UndistortionMap map, BuildUndistortionMap(input_calibration));
    undistorted = map.output;
    state->undistortion = std::move(map);
  }
  ASSIGN_OR_RETURN(state->geometry,
                   ComputeResizeGeometry(undistorted.width, undistorted.height, config.resize));
  ASSIGN_OR_RETURN(state->tracking_calibration, ResizeCalibration(undistorted, state->geometry));
  try {
    state->stream = options.high_priority_cuda_stream
                        ? MakeSessionStream(config.frontend.device, /*high_priority=*/true)
                        : CurrentSessionStream(config.frontend.device);
  } catch (const c10::Error& e) {
    return absl::FailedPreconditionError(
        absl::StrCat("TrackerSession: no CUDA stream on ", options.device, ": ", e.what_without_backtrace()));
  }
  // Everything the frontend allocates belongs to its stream (the caching allocator reuses a block only on
  // the stream it was made for).
  const std::optional<c10::StreamGuard> guard = state->UseStream();
  ASSIGN_OR_RETURN(state->frontend, Frontend::Create(config.frontend, state->tracking_calibration));
  state->external_loop_closure = config.loop_closure && options.external_loop_closure;
  if (config.loop_closure && !options.external_loop_closure) {
    ASSIGN_OR_RETURN(std::unique_ptr<DenseMatcher> matcher,
                     CorrelationMatcher::Create(config.frontend.matcher));
    ASSIGN_OR_RETURN(std::unique_ptr<LoopClosure> closure,
                     LoopClosure::Create(config.loops, std::move(matcher)));
    LoopClosureWorkerOptions worker_options;
    worker_options.apply_after_keyframes = config.loop_closure_apply_after_keyframes;
    worker_options.stream = state->stream;
    if (options.own_loop_closure_cuda_stream && state->stream.has_value()) {
      try {
        worker_options.stream = MakeSessionStream(config.frontend.device, /*high_priority=*/false);
      } catch (const c10::Error& e) {
        return absl::FailedPreconditionError(absl::StrCat("TrackerSession: no loop-closure CUDA stream on ",
                                                          options.device, ": ", e.what_without_backtrace()));
      }
    }
    state->loop_worker = std::make_unique<LoopClosureWorker>(std::move(closure), worker_options);
  }
  return std::unique_ptr<TrackerSession>(new TrackerSession(std::move(state)));
}

const CameraCalibration& TrackerSession::tracking_calibration() const { return state_->tracking_calibration; }
const CameraCalibration& TrackerSession::input_calibration() const { return state_->input_calibration; }

void TrackerSession::DropRefinementFrames() {
  state_->refine = false;
  state_->frames.clear();
  state_->frames.shrink_to_fit();
}

bool TrackerSession::finished() const { return state_->finished; }

absl::StatusOr<FrameTrackResult> TrackerSession::Track(int64_t timestamp_ns, const RgbImage& image) {
  State& s = *state_;
  if (s.finished) return absl::FailedPreconditionError("the session's sequence has finished");
  if (image.width != s.input_calibration.width || image.height != s.input_calibration.height) {
    return absl::InvalidArgumentError(absl::StrCat("frame of ", image.width, "x", image.height,
                                                   ", the session's camera is ", s.input_calibration.width,
                                                   "x", s.input_calibration.height));
  }
  Timer timer;
  const std::optional<c10::StreamGuard> guard = s.UseStream();
  try {
    ASSIGN_OR_RETURN(RgbImage prepared, s.Prepare(image));
    ASSIGN_OR_RETURN(TrackResult result, s.frontend->Track(timestamp_ns, prepared, s.Priors(prepared)));
    if (result.is_keyframe) RETURN_IF_ERROR(s.QueueMapUpdate(MapUpdate::Kind::kKeyframes));
    RETURN_IF_ERROR(s.AfterFrame(result.is_keyframe));
    if (s.refine) s.frames.emplace_back(timestamp_ns, prepared);
    s.last_image = std::move(prepared);
    FrameTrackResult out;
    out.frame_index = result.frame_index;
    out.is_keyframe = result.is_keyframe;
    out.tracking = result.state == TrackingState::kTracking;
    out.world_from_camera = result.world_from_camera;
    out.num_keyframes = s.frontend->num_keyframes();
    out.milliseconds = timer.ElapsedMilliseconds();
    ++s.stats.frames;
    s.stats.keyframes = s.frontend->num_keyframes();
    s.stats.tracking_seconds += timer.ElapsedSeconds();
    return out;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("TrackerSession::Track: ", e.what_without_backtrace()));
  }
}

absl::Status TrackerSession::Finish() {
  State& s = *state_;
  if (s.finished) return absl::OkStatus();
  if (s.frontend->num_frames() == 0) return absl::FailedPreconditionError("no frame was tracked");
  Timer timer;
  const std::optional<c10::StreamGuard> guard = s.UseStream();
  try {
    RETURN_IF_ERROR(s.FinishLoopClosure());
    RETURN_IF_ERROR(s.frontend->Finish(&s.last_image, s.Priors(s.last_image)));
    for (const auto& [timestamp_ns, image] : s.frames) {
      RETURN_IF_ERROR(s.frontend->RefineFramePose(timestamp_ns, image));
    }
    s.frames.clear();
    s.frames.shrink_to_fit();
    s.finished = true;
    RETURN_IF_ERROR(s.QueueMapUpdate(MapUpdate::Kind::kFinal));
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("TrackerSession::Finish: ", e.what_without_backtrace()));
  }
  s.stats.keyframes = s.frontend->num_keyframes();
  s.stats.finish_seconds = timer.ElapsedSeconds();
  return absl::OkStatus();
}

bool TrackerSession::external_loop_closure() const { return state_->external_loop_closure; }
int TrackerSession::loop_closure_apply_after_keyframes() const {
  return state_->config.loop_closure_apply_after_keyframes;
}
bool TrackerSession::tracking() const { return state_->frontend->state() == TrackingState::kTracking; }

absl::StatusOr<BackendSnapshot> TrackerSession::MakeBackendSnapshot(
    bool with_edges, bool final, const std::set<int64_t>& known_ids) const {
  const State& s = *state_;
  const std::optional<c10::StreamGuard> guard = s.UseStream();
  try {
    ASSIGN_OR_RETURN(FrontendSnapshot snapshot, s.frontend->Snapshot(with_edges));
    BackendSnapshot out;
    out.correction_version = snapshot.correction_version;
    out.ids = snapshot.ids;
    out.timestamps_ns = snapshot.timestamps_ns;
    auto host = [](const torch::Tensor& t) {
      const torch::Tensor c = t.to(torch::kCPU, torch::kFloat32).contiguous();
      return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
    };
    out.camera_from_world = host(snapshot.camera_from_world);
    out.depth_height = static_cast<int>(snapshot.inverse_depths.size(1));
    out.depth_width = static_cast<int>(snapshot.inverse_depths.size(2));
    out.inverse_depths = host(snapshot.inverse_depths);
    const std::vector<float> intrinsics = host(snapshot.intrinsics8);
    std::copy(intrinsics.begin(), intrinsics.end(), out.intrinsics8.begin());
    // Images only of the keyframes the backend has not seen (it keeps them).
    for (const int64_t id : out.ids) {
      if (known_ids.count(id) > 0) continue;
      ASSIGN_OR_RETURN(const int64_t index, s.frontend->buffer().IndexOfId(id));
      ASSIGN_OR_RETURN(RgbImage image, s.frontend->buffer().HostImage(index));
      out.images.emplace(id, std::move(image));
    }
    out.with_edges = with_edges;
    if (with_edges && !snapshot.edge_ii.empty()) {
      out.edge_ii = snapshot.edge_ii;
      out.edge_jj = snapshot.edge_jj;
      out.edge_targets = host(snapshot.edge_targets);
      out.edge_weights = host(snapshot.edge_weights);
    }
    out.final = final;
    return out;
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("TrackerSession::MakeBackendSnapshot: ", e.what_without_backtrace()));
  }
}

absl::Status TrackerSession::ApplyBackendOutput(const BackendOutput& output) {
  // A PGBA counts (and is applied) only when it corrected keyframes: an empty correction changes nothing.
  const bool corrected = output.pgba.has_value() && !output.correction_ids.empty();
  const std::optional<c10::StreamGuard> guard = state_->UseStream();
  try {
    return state_->ApplyLoopResult(
        output.accepted.size(), corrected ? std::optional<double>(output.pgba->seconds) : std::nullopt,
        output.snapshot_correction_version, output.correction_ids, output.corrections);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("TrackerSession::ApplyBackendOutput: ", e.what_without_backtrace()));
  }
}

std::vector<MapUpdate> TrackerSession::TakeMapUpdates() { return std::exchange(state_->map_updates, {}); }

Trajectory TrackerSession::FullTrajectory() const {
  const std::optional<c10::StreamGuard> guard = state_->UseStream();
  return state_->frontend->FullTrajectory();
}
Trajectory TrackerSession::KeyframeTrajectory() const {
  const std::optional<c10::StreamGuard> guard = state_->UseStream();
  return state_->frontend->KeyframeTrajectory();
}
TrackerSessionStats TrackerSession::stats() const {
  TrackerSessionStats stats = state_->stats;
  stats.frontend = state_->frontend->stats();
  return stats;
}

int64_t TrackerSession::memory_bytes() const {
  const State& s = *state_;
  const int64_t image_bytes =
      static_cast<int64_t>(s.tracking_calibration.width) * s.tracking_calibration.height * 3;
  // Per keyframe: the image, the 1/8 depth grid with its variance, and the matcher's feature pyramid
  // (about a third of an image's bytes at 1/8 resolution with its levels) - an estimate.
  // With a prior model also the int8 normals at tracking resolution (an image's bytes) and the prior's
  // float depth grid (a sixteenth of them).
  const int64_t prior_bytes = s.prior_model != nullptr ? image_bytes + image_bytes / 16 : 0;
  const int64_t keyframe_bytes = image_bytes + image_bytes / 4 + prior_bytes;
  return static_cast<int64_t>(s.frames.size()) * image_bytes + s.frontend->num_keyframes() * keyframe_bytes;
}

}  // namespace hislam
