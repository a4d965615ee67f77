#include "services/tracker/tracker_service.h"

#include <chrono>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/timer.h"
#include "proto/wire/convert.h"
#include "services/common/service_support.h"

namespace hislam::services {
namespace {

constexpr char kService[] = "hislam_tracker";

std::string NewSessionId() {
  static std::mutex mutex;
  static std::random_device device;
  std::lock_guard<std::mutex> lock(mutex);
  return absl::StrFormat("%08x%08x%08x%08x", device(), device(), device(), device());
}

grpc::Status Status(grpc::StatusCode code, const std::string& message) { return grpc::Status(code, message); }

// A peer's refusal to open a session's map or backend, as the client sees it: the client can do nothing
// about a peer failure but try later, unless its configuration was refused or the peer is full.
grpc::Status PeerOpenError(const std::string& peer, const grpc::Status& status) {
  const grpc::StatusCode code = status.error_code() == grpc::StatusCode::INVALID_ARGUMENT ||
                                        status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED
                                    ? status.error_code()
                                    : grpc::StatusCode::UNAVAILABLE;
  return Status(code, peer + ": " + status.error_message());
}

}  // namespace

TrackerService::TrackerService(TrackerServiceOptions options)
    : options_(std::move(options)), reaper_([this] { ReapIdleSessions(); }) {}

TrackerService::~TrackerService() {
  stop_.store(true);
  reaper_.join();
}

int64_t TrackerService::num_sessions() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int64_t>(sessions_.size());
}

std::shared_ptr<TrackerService::Session> TrackerService::Find(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(id);
  return it == sessions_.end() ? nullptr : it->second;
}

grpc::Status TrackerService::FindForCall(const grpc::ServerContext& context, const std::string& id,
                                         std::shared_ptr<Session>* session) {
  if (grpc::Status s = CheckToken(context, options_.token); !s.ok()) return s;
  if (id.empty()) return Status(grpc::StatusCode::INVALID_ARGUMENT, "session_id is required");
  *session = Find(id);
  if (*session == nullptr) return Status(grpc::StatusCode::NOT_FOUND, "unknown session " + id);
  (*session)->last_used_ns.store(SteadyNowNs());
  return grpc::Status::OK;
}

void TrackerService::Remove(const std::string& id, const std::string& reason) {
  std::shared_ptr<Session> session;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(id);
    if (it == sessions_.end()) return;
    session = std::move(it->second);
    sessions_.erase(it);
  }
  session->closed.store(true);
  {
    std::lock_guard<std::mutex> lock(session->stream_mutex);
    if (session->stream_context != nullptr) session->stream_context->TryCancel();
  }
  CloseMap(id);
  CloseBackend(id);
  LogEvent(kService, "session_closed", {{"session", id}, {"reason", reason}});
}

void TrackerService::CloseMap(const std::string& id) {
  if (options_.mapper == nullptr) return;
  grpc::ClientContext context;
  AddToken(&context, options_.mapper_token);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::CloseMapRequest request;
  request.set_session_id(id);
  v1::CloseMapResponse response;
  // Best effort: a mapper that is gone has lost the map anyway, and its idle timeout closes what stays.
  options_.mapper->CloseMap(&context, request, &response);
}

void TrackerService::CloseBackend(const std::string& id) {
  if (options_.backend == nullptr) return;
  grpc::ClientContext context;
  AddToken(&context, options_.backend_token);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::CloseBackendRequest request;
  request.set_session_id(id);
  v1::CloseBackendResponse response;
  options_.backend->CloseBackend(&context, request, &response);  // best effort, as CloseMap
}

grpc::Status TrackerService::MapperError(const grpc::Status& status) const {
  switch (status.error_code()) {
    case grpc::StatusCode::FAILED_PRECONDITION:  // e.g. nothing mapped yet
    case grpc::StatusCode::CANCELLED:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return Status(status.error_code(), "mapper: " + status.error_message());
    case grpc::StatusCode::NOT_FOUND:
      return Status(grpc::StatusCode::UNAVAILABLE, "the mapper lost the session's map (restarted?)");
    default:
      return Status(grpc::StatusCode::UNAVAILABLE, "mapper: " + status.error_message());
  }
}

void TrackerService::ReapIdleSessions() {
  while (!stop_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    std::vector<std::string> idle;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const int64_t now = SteadyNowNs();
      // A streaming session is idle too when its client sent nothing for the timeout (a stalled or
      // half-open stream): Remove cancels the stream.
      for (const auto& [id, session] : sessions_) {
        if (!session->finishing.load() &&
            now - session->last_used_ns.load() > static_cast<int64_t>(options_.idle_timeout_seconds * 1e9)) {
          idle.push_back(id);
        }
      }
    }
    for (const std::string& id : idle) Remove(id, "idle timeout");
  }
}

grpc::Status TrackerService::CreateSession(grpc::ServerContext* context,
                                           const v1::CreateSessionRequest* request,
                                           v1::CreateSessionResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  if (!request->has_calibration()) {
    return Status(grpc::StatusCode::INVALID_ARGUMENT, "CreateSession: calibration is required");
  }
  absl::StatusOr<CameraCalibration> calibration = wire::FromProto(request->calibration());
  if (!calibration.ok()) return ToGrpcStatus(calibration.status());
  {
    // The slot is reserved before the (slow) session creation so that concurrent calls cannot all pass.
    std::lock_guard<std::mutex> lock(mutex_);
    if (static_cast<int64_t>(sessions_.size()) + creating_ >= options_.max_sessions) {
      return Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                    absl::StrCat("the tracker serves its limit of ", options_.max_sessions, " sessions"));
    }
    ++creating_;
  }
  struct Reservation {
    TrackerService* service;
    ~Reservation() {
      std::lock_guard<std::mutex> lock(service->mutex_);
      --service->creating_;
    }
  } reservation{this};
  TrackerSessionOptions session_options;
  session_options.config_paths = options_.config_paths;
  session_options.config_overrides = request->config_overrides();
  session_options.device = options_.device;
  if (request->has_loop_closure()) session_options.loop_closure = request->loop_closure();
  session_options.external_loop_closure = options_.backend != nullptr;
  session_options.prior_model = options_.prior_model;
  absl::StatusOr<std::unique_ptr<TrackerSession>> tracker =
      TrackerSession::Create(session_options, *calibration);
  if (!tracker.ok()) return ToGrpcStatus(tracker.status());

  auto session = std::make_shared<Session>();
  session->id = NewSessionId();
  session->tracker = *std::move(tracker);
  session->last_used_ns.store(SteadyNowNs());
  session->rate_tokens = 2.0 * options_.max_frames_per_second;
  session->rate_time_ns = SteadyNowNs();
  const CameraCalibration tracking = session->tracker->tracking_calibration();
  if (options_.mapper != nullptr) {
    grpc::ClientContext mapper_context;
    AddToken(&mapper_context, options_.mapper_token);
    mapper_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::OpenMapRequest open;
    open.set_session_id(session->id);
    *open.mutable_calibration() = wire::ToProto(tracking);
    open.set_config_overrides(request->config_overrides());
    v1::OpenMapResponse opened;
    const grpc::Status status = options_.mapper->OpenMap(&mapper_context, open, &opened);
    if (!status.ok()) {
      CloseMap(session->id);  // it may have been created before the failure (a deadline)
      return PeerOpenError("mapper", status);
    }
    MapperFeederOptions feeder_options;
    feeder_options.deadline_seconds = options_.mapper_deadline_seconds;
    session->feeder =
        std::make_unique<MapperFeeder>(options_.mapper, session->id, options_.mapper_token, feeder_options);
  }
  if (session->tracker->external_loop_closure()) {
    grpc::ClientContext backend_context;
    AddToken(&backend_context, options_.backend_token);
    backend_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::OpenBackendRequest open;
    open.set_session_id(session->id);
    *open.mutable_calibration() = wire::ToProto(tracking);
    open.set_config_overrides(request->config_overrides());
    v1::OpenBackendResponse opened;
    const grpc::Status status = options_.backend->OpenBackend(&backend_context, open, &opened);
    if (!status.ok()) {
      CloseMap(session->id);
      CloseBackend(session->id);
      return PeerOpenError("backend", status);
    }
    Session* raw = session.get();
    auto snapshot = [raw](bool with_edges, bool final, const std::set<int64_t>& known) {
      std::lock_guard<std::mutex> lock(raw->mutex);
      return raw->tracker->MakeBackendSnapshot(with_edges, final, known);
    };
    auto apply = [raw](const BackendOutput& output) -> absl::Status {
      std::vector<MapUpdate> updates;
      absl::Status status;
      {
        std::lock_guard<std::mutex> lock(raw->mutex);
        status = raw->tracker->ApplyBackendOutput(output);
        updates = raw->tracker->TakeMapUpdates();
      }
      if (raw->feeder != nullptr) raw->feeder->Push(std::move(updates));
      return status;
    };
    session->backend = std::make_unique<BackendLink>(
        options_.backend, session->id, options_.backend_token, options_.backend_deadline_seconds,
        session->tracker->loop_closure_apply_after_keyframes(), snapshot, apply);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions_[session->id] = session;
  }
  response->set_session_id(session->id);
  *response->mutable_tracking_calibration() = wire::ToProto(tracking);
  response->set_idle_timeout_seconds(options_.idle_timeout_seconds);
  LogEvent(kService, "session_created",
           {{"session", session->id},
            {"input", absl::StrCat(calibration->width, "x", calibration->height)},
            {"tracking", absl::StrCat(tracking.width, "x", tracking.height)},
            {"peer", context->peer()}});
  return grpc::Status::OK;
}

grpc::Status TrackerService::CloseSession(grpc::ServerContext* context,
                                          const v1::CloseSessionRequest* request,
                                          v1::CloseSessionResponse* response) {
  std::shared_ptr<Session> session;
  if (grpc::Status s = FindForCall(*context, request->session_id(), &session); !s.ok()) return s;
  if (session->streaming.load()) {
    return Status(grpc::StatusCode::FAILED_PRECONDITION, "the session's frame stream is still open");
  }
  Remove(request->session_id(), "closed by client");
  return grpc::Status::OK;
}

grpc::Status TrackerService::StreamFrames(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::FrameResponse, v1::FrameRequest>* stream) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  v1::FrameRequest request;
  std::shared_ptr<Session> session;
  bool end_of_sequence = false;
  struct StreamingGuard {
    std::shared_ptr<Session> session;
    ~StreamingGuard() {
      if (session != nullptr) {
        {
          std::lock_guard<std::mutex> lock(session->stream_mutex);
          session->stream_context = nullptr;
        }
        session->last_used_ns.store(SteadyNowNs());
        session->streaming.store(false);
      }
    }
  } guard;
  while (stream->Read(&request)) {
    if (session == nullptr) {
      if (grpc::Status s = FindForCall(*context, request.session_id(), &session); !s.ok()) return s;
      bool expected = false;
      if (!session->streaming.compare_exchange_strong(expected, true)) {
        return Status(grpc::StatusCode::FAILED_PRECONDITION, "the session has a frame stream already");
      }
      guard.session = session;
      std::lock_guard<std::mutex> lock(session->stream_mutex);
      session->stream_context = context;
    } else if (request.session_id() != session->id) {
      return Status(grpc::StatusCode::INVALID_ARGUMENT, "a stream serves one session");
    }
    if (request.end_of_sequence()) {
      end_of_sequence = true;
      break;
    }
    if (session->closed.load()) return Status(grpc::StatusCode::NOT_FOUND, "the session was closed");
    session->last_used_ns.store(SteadyNowNs());
    Timer timer;
    v1::FrameResponse response;
    response.set_frame_index(request.frame().index());
    response.set_timestamp_ns(request.frame().timestamp_ns());
    {
      // Frame-rate limit: refuse rather than queue, so that one client cannot slow the others.
      const int64_t now = SteadyNowNs();
      session->rate_tokens = std::min(
          2.0 * options_.max_frames_per_second,
          session->rate_tokens + (now - session->rate_time_ns) * 1e-9 * options_.max_frames_per_second);
      session->rate_time_ns = now;
      if (session->rate_tokens < 1.0) {
        return Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      absl::StrCat("more than ", options_.max_frames_per_second, " frames per second"));
      }
      session->rate_tokens -= 1.0;
    }
    // The declared size is checked before decoding: a frame that claims another size is not decoded.
    const CameraCalibration& input = session->tracker->input_calibration();
    absl::StatusOr<RgbImage> image =
        !request.frame().has_image() ? absl::InvalidArgumentError("Frame.image is required")
        : request.frame().image().width() != input.width || request.frame().image().height() != input.height
            ? absl::InvalidArgumentError(absl::StrCat(
                  "frame of ", request.frame().image().width(), "x", request.frame().image().height(),
                  ", the session's camera is ", input.width, "x", input.height))
            : wire::FromProto(request.frame().image());
    std::vector<MapUpdate> updates;
    bool keyframe_for_backend = false;
    if (!image.ok()) {
      response.set_error(image.status().ToString());
    } else {
      std::lock_guard<std::mutex> lock(session->mutex);
      absl::StatusOr<FrameTrackResult> result =
          session->tracker->Track(request.frame().timestamp_ns(), *image);
      if (!result.ok()) {
        if (result.status().code() != absl::StatusCode::kInvalidArgument)
          return ToGrpcStatus(result.status());
        response.set_error(result.status().ToString());
      } else {
        *response.mutable_world_from_camera() = wire::ToProto(result->world_from_camera);
        response.set_is_keyframe(result->is_keyframe);
        response.set_state(result->tracking ? v1::TRACKING_STATE_TRACKING : v1::TRACKING_STATE_INITIALIZING);
        response.set_num_keyframes(result->num_keyframes);
        keyframe_for_backend = result->is_keyframe && result->tracking && session->backend != nullptr;
      }
      updates = session->tracker->TakeMapUpdates();
      if (session->tracker->memory_bytes() > options_.max_session_memory_bytes) {
        // First the frames kept for the final refinement go (the online poses stay); only keyframes
        // beyond the limit end the stream.
        session->tracker->DropRefinementFrames();
        LogEvent(kService, "refinement_frames_dropped", {{"session", session->id}});
        if (session->tracker->memory_bytes() > options_.max_session_memory_bytes) {
          if (session->feeder != nullptr) session->feeder->Push(std::move(updates));
          return Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat("the session's keyframes hold more than ",
                                     options_.max_session_memory_bytes >> 20, " MiB"));
        }
      }
    }
    if (session->feeder != nullptr) session->feeder->Push(std::move(updates));
    // After the keyframe's own map update, as in-process: the backend's output due now may follow it.
    if (keyframe_for_backend) session->backend->OnKeyframe();
    if (session->feeder != nullptr) response.set_map_version(session->feeder->map_version());
    response.set_server_milliseconds(timer.ElapsedMilliseconds());
    if (!stream->Write(response)) return Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  if (session == nullptr) return grpc::Status::OK;  // an empty stream
  // Without the marker the stream ended for another reason (closed early, cancelled, broken, a message over
  // the limit): the sequence stays open rather than being finished for good.
  if (!end_of_sequence) return grpc::Status::OK;
  // End of the sequence: finish tracking, then wait until the mapper has the final keyframes.
  v1::FrameResponse last;
  session->finishing.store(true);
  struct FinishingGuard {
    Session* session;
    ~FinishingGuard() {
      session->last_used_ns.store(SteadyNowNs());
      session->finishing.store(false);
    }
  } finishing{session.get()};
  if (session->backend != nullptr) {  // the backend's final passes come before the frontend's Finish
    if (absl::Status s = session->backend->RunFinalPasses(2.0 * options_.backend_deadline_seconds); !s.ok()) {
      LogEvent(kService, "final_backend_pass_failed", {{"session", session->id}, {"error", s.ToString()}});
    }
  }
  {
    std::lock_guard<std::mutex> lock(session->mutex);
    if (absl::Status s = session->tracker->Finish(); !s.ok()) return ToGrpcStatus(s);
    if (session->feeder != nullptr) session->feeder->Push(session->tracker->TakeMapUpdates());
    last.set_num_keyframes(session->tracker->stats().keyframes);
  }
  if (session->feeder != nullptr) {
    const absl::Status flushed = session->feeder->Flush(2.0 * options_.mapper_deadline_seconds);
    if (!flushed.ok()) {
      LogEvent(kService, "final_map_update_failed",
               {{"session", session->id}, {"error", flushed.ToString()}});
    }
    last.set_map_final(flushed.ok());
    last.set_map_version(session->feeder->map_version());
  }
  last.set_finished(true);
  stream->Write(last);
  const TrackerSessionStats stats = session->tracker->stats();
  LogEvent(kService, "sequence_finished",
           {{"session", session->id},
            {"frames", absl::StrCat(stats.frames)},
            {"keyframes", absl::StrCat(stats.keyframes)},
            {"loops", absl::StrCat(stats.loops_accepted)},
            {"tracking_seconds", absl::StrFormat("%.3f", stats.tracking_seconds)},
            {"finish_seconds", absl::StrFormat("%.3f", stats.finish_seconds)},
            {"keyframes_with_priors", absl::StrCat(stats.frontend.keyframes_with_depth_prior)},
            {"prior_failures", absl::StrCat(stats.frontend.prior_failures)},
            {"last_prior_error", stats.frontend.last_prior_error}});
  return grpc::Status::OK;
}

grpc::Status TrackerService::GetTrajectory(grpc::ServerContext* context,
                                           const v1::GetTrajectoryRequest* request,
                                           v1::GetTrajectoryResponse* response) {
  std::shared_ptr<Session> session;
  if (grpc::Status s = FindForCall(*context, request->session_id(), &session); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(session->mutex);
  const Trajectory trajectory =
      request->keyframes_only() ? session->tracker->KeyframeTrajectory() : session->tracker->FullTrajectory();
  *response->mutable_trajectory() = wire::ToProto(trajectory);
  response->set_final(session->tracker->finished());
  return grpc::Status::OK;
}

grpc::Status TrackerService::GetMesh(grpc::ServerContext* context, const v1::GetMeshRequest* request,
                                     grpc::ServerWriter<v1::MeshChunk>* writer) {
  std::shared_ptr<Session> session;
  if (grpc::Status s = FindForCall(*context, request->session_id(), &session); !s.ok()) return s;
  if (options_.mapper == nullptr) {
    return Status(grpc::StatusCode::FAILED_PRECONDITION, "this deployment has no mapper");
  }
  grpc::ClientContext mapper_context;
  AddToken(&mapper_context, options_.mapper_token);
  mapper_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
  v1::MapperMeshRequest forward;
  forward.set_session_id(session->id);
  if (request->has_newer_than()) forward.set_newer_than(request->newer_than());
  std::unique_ptr<grpc::ClientReader<v1::MeshChunk>> reader =
      options_.mapper->GetMesh(&mapper_context, forward);
  v1::MeshChunk chunk;
  while (reader->Read(&chunk)) {
    if (!writer->Write(chunk)) {
      mapper_context.TryCancel();
      reader->Finish();
      return Status(grpc::StatusCode::CANCELLED, "client went away");
    }
  }
  const grpc::Status status = reader->Finish();
  if (!status.ok()) return MapperError(status);
  return grpc::Status::OK;
}

grpc::Status TrackerService::WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                                      grpc::ServerWriter<v1::MapVersion>* writer) {
  std::shared_ptr<Session> session;
  if (grpc::Status s = FindForCall(*context, request->session_id(), &session); !s.ok()) return s;
  if (options_.mapper == nullptr) {
    return Status(grpc::StatusCode::FAILED_PRECONDITION, "this deployment has no mapper");
  }
  int64_t sent = -1;
  while (!context->IsCancelled() && !session->closed.load()) {
    grpc::ClientContext mapper_context;
    AddToken(&mapper_context, options_.mapper_token);
    mapper_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::MapVersionRequest query;
    query.set_session_id(session->id);
    v1::MapVersionResponse version;
    const grpc::Status status = options_.mapper->GetMapVersion(&mapper_context, query, &version);
    if (session->closed.load()) return grpc::Status::OK;  // closed meanwhile: the watch simply ends
    if (!status.ok()) return MapperError(status);
    if (version.version() != sent) {
      v1::MapVersion message;
      message.set_version(version.version());
      message.set_keyframes(version.keyframes());
      message.set_final(version.final());
      if (!writer->Write(message)) return grpc::Status::OK;
      sent = version.version();
      if (version.final()) return grpc::Status::OK;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  return grpc::Status::OK;
}

}  // namespace hislam::services
