// The tracker service: the public hislam.v1.Slam API. Each session is one camera with its own
// TrackerSession (frontend, loop closure, trajectory; common/pipeline/tracker_session.h), its own map on the
// mapper service (fed by a MapperFeeder) and its own limits. Sessions end with CloseSession or after
// idle_timeout_seconds without a call.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "common/pipeline/tracker_session.h"
#include "hislam/v1/backend_service.grpc.pb.h"
#include "hislam/v1/mapper_service.grpc.pb.h"
#include "hislam/v1/slam_service.grpc.pb.h"
#include "services/tracker/backend_link.h"
#include "services/tracker/mapper_feeder.h"

namespace hislam::services {

struct TrackerServiceOptions {
  std::vector<std::string> config_paths;
  std::string device = "cpu";
  std::string token;         // what clients must present; empty: no authentication
  std::string mapper_token;  // what this service presents to the mapper
  // The mapper service's stub; null: sessions have no map (GetMesh is FAILED_PRECONDITION).
  std::shared_ptr<v1::Mapper::Stub> mapper;
  double mapper_deadline_seconds = 300.0;  // per update (a final update runs the map's last iterations)
  // The loop-closure backend service's stub; null: loop closure runs in this process (its own thread).
  std::shared_ptr<v1::Backend::Stub> backend;
  std::string backend_token;
  double backend_deadline_seconds = 120.0;  // per snapshot
  int64_t max_sessions = 4;
  double max_frames_per_second = 120.0;  // per session, over a 2 s burst; above it RESOURCE_EXHAUSTED
  int64_t max_session_memory_bytes = int64_t{2} << 30;
  double idle_timeout_seconds = 300.0;
  // Monocular prior network for every session (--prior-model); null: no priors.
  std::shared_ptr<PriorModel> prior_model;
};

class TrackerService final : public v1::Slam::Service {
 public:
  explicit TrackerService(TrackerServiceOptions options);
  ~TrackerService() override;

  grpc::Status CreateSession(grpc::ServerContext* context, const v1::CreateSessionRequest* request,
                             v1::CreateSessionResponse* response) override;
  grpc::Status CloseSession(grpc::ServerContext* context, const v1::CloseSessionRequest* request,
                            v1::CloseSessionResponse* response) override;
  grpc::Status StreamFrames(grpc::ServerContext* context,
                            grpc::ServerReaderWriter<v1::FrameResponse, v1::FrameRequest>* stream) override;
  grpc::Status GetTrajectory(grpc::ServerContext* context, const v1::GetTrajectoryRequest* request,
                             v1::GetTrajectoryResponse* response) override;
  grpc::Status GetMesh(grpc::ServerContext* context, const v1::GetMeshRequest* request,
                       grpc::ServerWriter<v1::MeshChunk>* writer) override;
  grpc::Status WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                        grpc::ServerWriter<v1::MapVersion>* writer) override;

  int64_t num_sessions() const;

 private:
  struct Session {
    std::string id;
    std::mutex mutex;  // serialises the TrackerSession
    std::unique_ptr<TrackerSession> tracker;
    std::unique_ptr<MapperFeeder> feeder;
    std::unique_ptr<BackendLink> backend;  // last: destroyed first (its thread uses the members above)
    std::atomic<bool> streaming{false};
    std::atomic<bool> closed{false};
    std::atomic<bool> finishing{false};  // the end of the sequence is being computed: not idle
    std::atomic<int64_t> last_used_ns{0};
    // The open frame stream's context, so that the reaper can end a stream whose client stopped sending.
    std::mutex stream_mutex;
    grpc::ServerContext* stream_context = nullptr;
    // Frame-rate limit: a token bucket refilled at max_frames_per_second.
    double rate_tokens = 0.0;
    int64_t rate_time_ns = 0;
  };
  std::shared_ptr<Session> Find(const std::string& id);
  void CloseMap(const std::string& id);
  void CloseBackend(const std::string& id);
  // A mapper failure as the client should see it: its own error only where the client can act on it.
  grpc::Status MapperError(const grpc::Status& status) const;
  grpc::Status FindForCall(const grpc::ServerContext& context, const std::string& id,
                           std::shared_ptr<Session>* session);
  void Remove(const std::string& id, const std::string& reason);
  void ReapIdleSessions();

  TrackerServiceOptions options_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  int64_t creating_ = 0;  // CreateSession calls between their limit check and their insertion
  std::atomic<bool> stop_{false};
  std::thread reaper_;
};

}  // namespace hislam::services
