#include "services/backend/backend_service.h"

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
    : options_(std::move(options)),
      sessions_(kService, "backend", options_.max_sessions, options_.idle_timeout_seconds) {}

grpc::Status BackendService::OpenBackend(grpc::ServerContext* context, const v1::OpenBackendRequest* request,
                                         v1::OpenBackendResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  if (request->session_id().empty()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "OpenBackend: session_id is required");
  }
  absl::StatusOr<CameraCalibration> calibration = wire::FromProto(request->calibration());
  if (!calibration.ok()) return ToGrpcStatus(calibration.status());
  if (grpc::Status s = sessions_.CheckRoom(request->session_id(), "OpenBackend"); !s.ok()) return s;
  BackendSessionOptions session_options;
  session_options.config_paths = options_.config_paths;
  session_options.config_overrides = request->config_overrides();
  session_options.device = options_.device;
  absl::StatusOr<std::unique_ptr<BackendSession>> session =
      BackendSession::Create(session_options, *calibration);
  if (!session.ok()) return ToGrpcStatus(session.status());
  auto entry = std::make_shared<Entry>();
  entry->session = *std::move(session);
  return sessions_.Insert(request->session_id(), std::move(entry), "OpenBackend");
}

grpc::Status BackendService::CloseBackend(grpc::ServerContext* context,
                                          const v1::CloseBackendRequest* request,
                                          v1::CloseBackendResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Entry> entry = sessions_.Remove(request->session_id());
  if (entry == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "CloseBackend: unknown session");
  std::lock_guard<std::mutex> lock(entry->mutex);  // a snapshot in progress finishes first
  return grpc::Status::OK;
}

grpc::Status BackendService::Process(grpc::ServerContext* context, const v1::ProcessRequest* request,
                                     v1::ProcessResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Entry> entry = sessions_.Find(request->session_id());
  if (entry == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "Process: unknown session");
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
