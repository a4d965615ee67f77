// The neural-mapper service (hislam.v1.Mapper): one MapperSession (common/pipeline/mapper_session.h) per
// tracker session, fed keyframe states by the tracker, serving meshes and map versions.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "common/pipeline/mapper_session.h"
#include "hislam/v1/mapper_service.grpc.pb.h"
#include "services/common/session_registry.h"

namespace hislam::services {

struct MapperServiceOptions {
  std::vector<std::string> config_paths;  // YAML (the `mapper:` section is read)
  std::string device = "cpu";
  std::string token;         // bearer token the tracker must present; empty: none
  int64_t max_sessions = 8;  // maps held at once; more is RESOURCE_EXHAUSTED
  size_t mesh_chunk_bytes = 4u << 20;
  // Maps without a call for this long are closed (their tracker went away). Longer than the tracker's
  // session idle timeout (300 s), so that a live session's map is never closed under it. Default 900 s.
  double idle_timeout_seconds = 900.0;
};

class MapperService final : public v1::Mapper::Service {
 public:
  explicit MapperService(MapperServiceOptions options);

  grpc::Status OpenMap(grpc::ServerContext* context, const v1::OpenMapRequest* request,
                       v1::OpenMapResponse* response) override;
  grpc::Status CloseMap(grpc::ServerContext* context, const v1::CloseMapRequest* request,
                        v1::CloseMapResponse* response) override;
  grpc::Status UpdateKeyframes(grpc::ServerContext* context, const v1::UpdateKeyframesRequest* request,
                               v1::UpdateKeyframesResponse* response) override;
  grpc::Status GetMesh(grpc::ServerContext* context, const v1::MapperMeshRequest* request,
                       grpc::ServerWriter<v1::MeshChunk>* writer) override;
  grpc::Status GetMapVersion(grpc::ServerContext* context, const v1::MapVersionRequest* request,
                             v1::MapVersionResponse* response) override;

 private:
  struct Map {
    std::mutex mutex;  // held while an update trains the map
    std::unique_ptr<MapperSession> session;
    std::map<int64_t, KeyframeState> keyframes;  // the last full state of every current keyframe
    int64_t next_update_index = 0;
    // Readable without the mutex (GetMapVersion must not wait for a training update).
    std::atomic<int64_t> version{0}, num_keyframes{0}, last_used_ns{0};
    std::atomic<bool> final{false};
  };

  MapperServiceOptions options_;
  SessionRegistry<Map> maps_;
};

}  // namespace hislam::services
