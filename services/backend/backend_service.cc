#include "services/backend/backend_service.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "proto/wire/convert.h"
#include "services/common/backend_messages.h"
#include "services/common/service_support.h"

namespace hislam::services {
namespace {

constexpr char kService[] = "hislam_backend";

}  // namespace

BackendService::BackendService(BackendServiceOptions options)
    : options_(std::move(options)), reaper_([this] { ReapIdle(); }) {}

BackendService::~BackendService() {
  stop_.store(true);
  reaper_.join();
}

void BackendService::ReapIdle() {
  while (!stop_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    std::vector<std::string> idle;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const int64_t now = SteadyNowNs();
      for (auto it = sessions_.begin(); it != sessions_.end();) {
        if (now - it->second->last_used_ns.load() >
            static_cast<int64_t>(options_.idle_timeout_seconds * 1e9)) {
          idle.push_back(it->first);
          it = sessions_.erase(it);
        } else {
          ++it;
        }
      }
    }
    for (const std::string& id : idle)
      LogEvent(kService, "backend_closed", {{"session", id}, {"reason", "idle timeout"}});
  }
}

grpc::Status BackendService::OpenBackend(grpc::ServerContext* context, const v1::OpenBackendRequest* request,
                                         v1::OpenBackendResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  if (request->session_id().empty()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "OpenBackend: session_id is required");
  }
  absl::StatusOr<CameraCalibration> calibration = wire::FromProto(request->calibration());
  if (!calibration.ok()) return ToGrpcStatus(calibration.status());
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (sessions_.count(request->session_id()) > 0) {
      return grpc::Status(grpc::StatusCode::ALREADY_EXISTS, "OpenBackend: session exists");
    }
    if (static_cast<int64_t>(sessions_.size()) >= options_.max_sessions) {
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("the backend holds its limit of ", options_.max_sessions, " sessions"));
    }
  }
  BackendSessionOptions session_options;
  session_options.config_paths = options_.config_paths;
  session_options.config_overrides = request->config_overrides();
  session_options.device = options_.device;
  absl::StatusOr<std::unique_ptr<BackendSession>> session =
      BackendSession::Create(session_options, *calibration);
  if (!session.ok()) return ToGrpcStatus(session.status());
  auto entry = std::make_shared<Entry>();
  entry->session = *std::move(session);
  entry->last_used_ns.store(SteadyNowNs());
  std::lock_guard<std::mutex> lock(mutex_);
  if (static_cast<int64_t>(sessions_.size()) >= options_.max_sessions) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "the backend is full");
  }
  if (!sessions_.emplace(request->session_id(), entry).second) {
    return grpc::Status(grpc::StatusCode::ALREADY_EXISTS, "OpenBackend: session exists");
  }
  LogEvent(kService, "backend_opened", {{"session", request->session_id()}});
  return grpc::Status::OK;
}

grpc::Status BackendService::CloseBackend(grpc::ServerContext* context,
                                          const v1::CloseBackendRequest* request,
                                          v1::CloseBackendResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(mutex_);
  if (sessions_.erase(request->session_id()) == 0) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "CloseBackend: unknown session");
  }
  LogEvent(kService, "backend_closed", {{"session", request->session_id()}});
  return grpc::Status::OK;
}

grpc::Status BackendService::Process(grpc::ServerContext* context, const v1::ProcessRequest* request,
                                     v1::ProcessResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Entry> entry;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(request->session_id());
    if (it == sessions_.end()) return grpc::Status(grpc::StatusCode::NOT_FOUND, "Process: unknown session");
    entry = it->second;
  }
  entry->last_used_ns.store(SteadyNowNs());
  absl::StatusOr<BackendSnapshot> snapshot = FromProto(*request);
  if (!snapshot.ok()) return ToGrpcStatus(snapshot.status());
  std::lock_guard<std::mutex> lock(entry->mutex);
  absl::StatusOr<BackendOutput> output = entry->session->Process(*snapshot);
  if (!output.ok()) return ToGrpcStatus(output.status());
  *response = ToProto(*output);
  for (const int64_t id : entry->session->known_ids()) response->add_known_ids(id);
  if (!output->accepted.empty() || output->pgba.has_value()) {
    LogEvent(kService, "loop_closure",
             {{"session", request->session_id()},
              {"loops", absl::StrCat(output->accepted.size())},
              {"pgba_seconds", output->pgba ? absl::StrFormat("%.3f", output->pgba->seconds) : "-"}});
  }
  entry->last_used_ns.store(SteadyNowNs());
  return grpc::Status::OK;
}

}  // namespace hislam::services
