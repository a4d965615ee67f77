#include "services/mapper/mapper_service.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "proto/wire/convert.h"
#include "proto/wire/mesh_chunks.h"
#include "proto/wire/packed_array.h"
#include "services/common/service_support.h"

namespace hislam::services {
namespace {

constexpr char kService[] = "hislam_mapper";

grpc::Status Invalid(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message);
}

// Applies a geometry update to the stored state of the same keyframe.
absl::Status ApplyGeometry(const v1::KeyframeGeometry& geometry, KeyframeState* state) {
  absl::StatusOr<Se3d> pose = wire::FromProto(geometry.world_from_camera());
  if (!pose.ok()) return pose.status();
  const size_t cells = static_cast<size_t>(state->depth_width) * state->depth_height;
  const std::string name = absl::StrCat("KeyframeGeometry(id=", geometry.id(), ")");
  std::vector<float> inverse_depth, variance;
  if (absl::Status s =
          wire::UnpackLittleEndian(geometry.inverse_depth(), cells, name + ".inverse_depth", &inverse_depth);
      !s.ok())
    return s;
  if (absl::Status s =
          wire::UnpackLittleEndian(geometry.depth_variance(), cells, name + ".depth_variance", &variance);
      !s.ok())
    return s;
  for (size_t p = 0; p < cells; ++p) {
    if (!std::isfinite(inverse_depth[p]) || inverse_depth[p] < 0.0f || !std::isfinite(variance[p]) ||
        variance[p] < 0.0f) {
      return absl::InvalidArgumentError(name + ": inverse depth and variance must be finite and >= 0");
    }
  }
  if (absl::Status s = wire::CheckPriorAlignment(geometry.prior_alignment(), name + ".prior_alignment");
      !s.ok())
    return s;
  state->world_from_camera = *pose;
  state->inverse_depth = std::move(inverse_depth);
  state->depth_variance = std::move(variance);
  state->prior_alignment.assign(geometry.prior_alignment().begin(), geometry.prior_alignment().end());
  return absl::OkStatus();
}

}  // namespace

MapperService::MapperService(MapperServiceOptions options)
    : options_(std::move(options)),
      maps_(kService, "map", options_.max_sessions, options_.idle_timeout_seconds) {}

grpc::Status MapperService::OpenMap(grpc::ServerContext* context, const v1::OpenMapRequest* request,
                                    v1::OpenMapResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  if (request->session_id().empty()) return Invalid("OpenMap: session_id is required");
  absl::StatusOr<CameraCalibration> calibration = wire::FromProto(request->calibration());
  if (!calibration.ok()) return ToGrpcStatus(calibration.status());
  if (grpc::Status s = maps_.CheckRoom(request->session_id(), "OpenMap"); !s.ok()) return s;
  MapperSessionOptions session_options;
  session_options.config_paths = options_.config_paths;
  session_options.config_overrides = request->config_overrides();
  session_options.device = options_.device;
  absl::StatusOr<std::unique_ptr<MapperSession>> session =
      MapperSession::Create(session_options, *calibration);
  if (!session.ok()) return ToGrpcStatus(session.status());
  auto map = std::make_shared<Map>();
  map->session = *std::move(session);
  return maps_.Insert(request->session_id(), std::move(map), "OpenMap");
}

grpc::Status MapperService::CloseMap(grpc::ServerContext* context, const v1::CloseMapRequest* request,
                                     v1::CloseMapResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Map> map = maps_.Remove(request->session_id());
  if (map == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "CloseMap: unknown session");
  std::lock_guard<std::mutex> lock(map->mutex);  // an update in progress finishes first
  return grpc::Status::OK;
}

grpc::Status MapperService::UpdateKeyframes(grpc::ServerContext* context,
                                            const v1::UpdateKeyframesRequest* request,
                                            v1::UpdateKeyframesResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Map> map = maps_.Find(request->session_id());
  if (map == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "UpdateKeyframes: unknown session");
  std::lock_guard<std::mutex> lock(map->mutex);
  response->set_next_update_index(map->next_update_index);
  if (request->update_index() < map->next_update_index) {  // a retry of an update already applied
    response->set_map_version(map->session->version());
    response->set_applied(false);
    return grpc::Status::OK;
  }
  if (request->update_index() != map->next_update_index) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        absl::StrCat("UpdateKeyframes: expected update ", map->next_update_index, ", got ",
                                     request->update_index()));
  }
  // Build the new keyframe set aside: a bad update leaves the map as it was.
  std::map<int64_t, KeyframeState> next;
  for (const v1::KeyframeState& keyframe : request->new_keyframes()) {
    absl::StatusOr<KeyframeState> state = wire::FromProto(keyframe);
    if (!state.ok()) return ToGrpcStatus(state.status());
    const int64_t id = state->id;
    if (!next.emplace(id, *std::move(state)).second) return Invalid(absl::StrCat("keyframe ", id, " twice"));
  }
  for (const v1::KeyframeGeometry& geometry : request->known_keyframes()) {
    auto known = map->keyframes.find(geometry.id());
    if (known == map->keyframes.end()) {
      return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                          absl::StrCat("keyframe ", geometry.id(), " was never sent in full"));
    }
    KeyframeState state = known->second;
    if (absl::Status s = ApplyGeometry(geometry, &state); !s.ok()) return ToGrpcStatus(s);
    if (!next.emplace(geometry.id(), std::move(state)).second) {
      return Invalid(absl::StrCat("keyframe ", geometry.id(), " twice"));
    }
  }
  if (request->staging()) {  // store the new keyframes only
    if (!request->known_keyframes().empty())
      return Invalid("UpdateKeyframes: a staging update has new keyframes only");
    for (auto& [id, state] : next) map->keyframes[id] = std::move(state);
    ++map->next_update_index;
    response->set_map_version(map->session->version());
    response->set_applied(true);
    response->set_next_update_index(map->next_update_index);
    return grpc::Status::OK;
  }
  // Staged keyframes not yet in a full update count as known: the full update that follows lists them.
  std::vector<KeyframeState> states;  // ids increase in the tracker's buffer order
  for (const auto& [id, state] : next) states.push_back(state);
  absl::Status applied;
  switch (request->kind()) {
    case v1::UPDATE_KIND_KEYFRAMES:
      applied = map->session->OnKeyframes(states);
      break;
    case v1::UPDATE_KIND_GLOBAL_UPDATE:
      applied = map->session->OnGlobalUpdate(states);
      break;
    case v1::UPDATE_KIND_FINAL:
      applied = map->session->OnFinal(states);
      break;
    default:
      return Invalid("UpdateKeyframes: kind is required");
  }
  if (!applied.ok()) return ToGrpcStatus(applied);
  map->keyframes = std::move(next);
  ++map->next_update_index;
  map->version.store(map->session->version());
  map->num_keyframes.store(static_cast<int64_t>(map->keyframes.size()));
  map->final.store(map->session->finished());
  response->set_map_version(map->session->version());
  response->set_applied(true);
  response->set_next_update_index(map->next_update_index);
  return grpc::Status::OK;
}

grpc::Status MapperService::GetMesh(grpc::ServerContext* context, const v1::MapperMeshRequest* request,
                                    grpc::ServerWriter<v1::MeshChunk>* writer) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Map> map = maps_.Find(request->session_id());
  if (map == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "GetMesh: unknown session");
  // Only the copy of the field is taken under the map's lock; the seconds of meshing run without it, so the
  // tracker's map updates of this session go on meanwhile.
  MapperSession::MeshJob job;
  {
    std::lock_guard<std::mutex> lock(map->mutex);
    if (request->has_newer_than() && map->session->version() <= request->newer_than())
      return grpc::Status::OK;
    absl::StatusOr<MapperSession::MeshJob> prepared = map->session->PrepareMesh();
    if (!prepared.ok()) return ToGrpcStatus(prepared.status());
    job = *std::move(prepared);
  }
  if (!job.mesh.has_value()) {
    absl::StatusOr<TriangleMesh> extracted = job.extract();
    if (!extracted.ok()) return ToGrpcStatus(extracted.status());
    job.mesh = *std::move(extracted);
    std::lock_guard<std::mutex> lock(map->mutex);
    map->session->CacheMesh(job.version, *job.mesh);
  }
  absl::StatusOr<std::vector<v1::MeshChunk>> chunks =
      wire::SplitMesh(*job.mesh, options_.mesh_chunk_bytes, job.version);
  if (!chunks.ok()) return ToGrpcStatus(chunks.status());
  for (const v1::MeshChunk& chunk : *chunks) {
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  return grpc::Status::OK;
}

grpc::Status MapperService::GetMapVersion(grpc::ServerContext* context, const v1::MapVersionRequest* request,
                                          v1::MapVersionResponse* response) {
  if (grpc::Status s = CheckToken(*context, options_.token); !s.ok()) return s;
  std::shared_ptr<Map> map = maps_.Find(request->session_id());
  if (map == nullptr) return grpc::Status(grpc::StatusCode::NOT_FOUND, "GetMapVersion: unknown session");
  response->set_version(map->version.load());
  response->set_keyframes(map->num_keyframes.load());
  response->set_final(map->final.load());
  return grpc::Status::OK;
}

}  // namespace hislam::services
