// The loop-closure backend service (hislam.v1.Backend): one BackendSession (common/pipeline/
// backend_session.h) per tracker session; the tracker sends snapshots, the backend answers with loops and
// global updates.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "common/pipeline/backend_session.h"
#include "hislam/v1/backend_service.grpc.pb.h"
#include "services/common/session_registry.h"

namespace hislam::services {

struct BackendServiceOptions {
  std::vector<std::string> config_paths;
  std::string device = "cpu";
  std::string token;
  int64_t max_sessions = 8;
  double idle_timeout_seconds = 900.0;  // as the mapper's: longer than the tracker's session timeout
};

class BackendService final : public v1::Backend::Service {
 public:
  explicit BackendService(BackendServiceOptions options);

  grpc::Status OpenBackend(grpc::ServerContext* context, const v1::OpenBackendRequest* request,
                           v1::OpenBackendResponse* response) override;
  grpc::Status CloseBackend(grpc::ServerContext* context, const v1::CloseBackendRequest* request,
                            v1::CloseBackendResponse* response) override;
  grpc::Status Process(grpc::ServerContext* context, const v1::ProcessRequest* request,
                       v1::ProcessResponse* response) override;

 private:
  struct Entry {
    std::mutex mutex;
    std::unique_ptr<BackendSession> session;
    std::atomic<int64_t> last_used_ns{0};
  };

  BackendServiceOptions options_;
  SessionRegistry<Entry> sessions_;
};

}  // namespace hislam::services
