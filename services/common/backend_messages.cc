#include "services/common/backend_messages.h"

#include "absl/strings/str_cat.h"
#include "proto/wire/convert.h"
#include "proto/wire/packed_array.h"

namespace hislam::services {

absl::StatusOr<v1::ProcessRequest> ToProto(const BackendSnapshot& snapshot, const std::string& session_id) {
  v1::ProcessRequest request;
  request.set_session_id(session_id);
  request.set_correction_version(snapshot.correction_version);
  for (size_t k = 0; k < snapshot.ids.size(); ++k) {
    v1::SnapshotKeyframe* keyframe = request.add_keyframes();
    keyframe->set_id(snapshot.ids[k]);
    keyframe->set_timestamp_ns(snapshot.timestamps_ns[k]);
    for (int c = 0; c < 7; ++c) keyframe->add_camera_from_world(snapshot.camera_from_world[7 * k + c]);
    auto image = snapshot.images.find(snapshot.ids[k]);
    if (image != snapshot.images.end()) {
      wire::ImageEncodeOptions png;
      png.format = v1::IMAGE_FORMAT_PNG;
      absl::StatusOr<v1::EncodedImage> encoded = wire::ToProto(image->second, png);
      if (!encoded.ok()) return encoded.status();
      *keyframe->mutable_image() = *std::move(encoded);
    }
  }
  request.set_depth_width(snapshot.depth_width);
  request.set_depth_height(snapshot.depth_height);
  request.set_inverse_depths(wire::PackLittleEndian(snapshot.inverse_depths));
  for (const float v : snapshot.intrinsics8) request.add_intrinsics8(v);
  request.set_with_edges(snapshot.with_edges);
  for (const int64_t i : snapshot.edge_ii) request.add_edge_ii(i);
  for (const int64_t j : snapshot.edge_jj) request.add_edge_jj(j);
  request.set_edge_targets(wire::PackLittleEndian(snapshot.edge_targets));
  request.set_edge_weights(wire::PackLittleEndian(snapshot.edge_weights));
  request.set_final(snapshot.final);
  return request;
}

absl::StatusOr<BackendSnapshot> FromProto(const v1::ProcessRequest& request) {
  BackendSnapshot snapshot;
  snapshot.correction_version = request.correction_version();
  const int n = request.keyframes_size();
  if (request.depth_width() <= 0 || request.depth_height() <= 0 || request.depth_width() > 4096 ||
      request.depth_height() > 4096) {
    return absl::InvalidArgumentError("ProcessRequest: bad depth grid size");
  }
  snapshot.depth_width = request.depth_width();
  snapshot.depth_height = request.depth_height();
  const size_t cells = static_cast<size_t>(snapshot.depth_width) * snapshot.depth_height;
  for (const v1::SnapshotKeyframe& keyframe : request.keyframes()) {
    if (keyframe.camera_from_world_size() != 7) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframe ", keyframe.id(), ": camera_from_world needs 7 values"));
    }
    if (!snapshot.ids.empty() && keyframe.id() <= snapshot.ids.back()) {
      return absl::InvalidArgumentError("ProcessRequest: keyframe ids must increase");
    }
    snapshot.ids.push_back(keyframe.id());
    snapshot.timestamps_ns.push_back(keyframe.timestamp_ns());
    snapshot.camera_from_world.insert(snapshot.camera_from_world.end(), keyframe.camera_from_world().begin(),
                                      keyframe.camera_from_world().end());
    if (keyframe.has_image()) {
      absl::StatusOr<RgbImage> image = wire::FromProto(keyframe.image());
      if (!image.ok()) return image.status();
      snapshot.images.emplace(keyframe.id(), *std::move(image));
    }
  }
  if (absl::Status s = wire::UnpackLittleEndian(request.inverse_depths(), n * cells,
                                                "ProcessRequest.inverse_depths", &snapshot.inverse_depths);
      !s.ok())
    return s;
  if (request.intrinsics8_size() != 4)
    return absl::InvalidArgumentError("ProcessRequest: intrinsics8 needs 4 values");
  for (int c = 0; c < 4; ++c) snapshot.intrinsics8[c] = request.intrinsics8(c);
  snapshot.with_edges = request.with_edges();
  snapshot.edge_ii.assign(request.edge_ii().begin(), request.edge_ii().end());
  snapshot.edge_jj.assign(request.edge_jj().begin(), request.edge_jj().end());
  if (snapshot.edge_ii.size() != snapshot.edge_jj.size()) {
    return absl::InvalidArgumentError("ProcessRequest: edge_ii and edge_jj differ in length");
  }
  const size_t edge_values = snapshot.edge_ii.size() * cells * 2;
  if (absl::Status s = wire::UnpackLittleEndian(request.edge_targets(), edge_values,
                                                "ProcessRequest.edge_targets", &snapshot.edge_targets);
      !s.ok())
    return s;
  if (absl::Status s = wire::UnpackLittleEndian(request.edge_weights(), edge_values,
                                                "ProcessRequest.edge_weights", &snapshot.edge_weights);
      !s.ok())
    return s;
  snapshot.final = request.final();
  return snapshot;
}

v1::ProcessResponse ToProto(const BackendOutput& output) {
  v1::ProcessResponse response;
  response.set_queries(output.queries);
  response.set_candidates(output.candidates);
  for (const BackendLoop& loop : output.accepted) {
    v1::LoopPair* pair = response.add_accepted();
    pair->set_query_id(loop.query_id);
    pair->set_match_id(loop.match_id);
    pair->set_flow_distance(loop.flow_distance);
    pair->set_rotation_deg(loop.rotation_deg);
    pair->set_forward_mean_weight(loop.forward_mean_weight);
    pair->set_backward_mean_weight(loop.backward_mean_weight);
  }
  if (output.pgba.has_value()) {
    v1::PgbaRun* run = response.mutable_pgba();
    run->set_keyframes(output.pgba->num_keyframes);
    run->set_loop_edges(output.pgba->num_loop_edges);
    run->set_factors(output.pgba->num_factors);
    run->set_reprojection_cost_before(output.pgba->reprojection_cost_before);
    run->set_reprojection_cost_after(output.pgba->reprojection_cost_after);
    run->set_iterations(output.pgba->iterations);
    run->set_seconds(output.pgba->seconds);
  }
  for (size_t k = 0; k < output.correction_ids.size(); ++k) {
    response.add_correction_ids(output.correction_ids[k]);
    *response.add_corrections() = wire::ToProto(output.corrections[k]);
  }
  response.set_wants_edges(output.wants_edges);
  return response;
}

absl::StatusOr<BackendOutput> FromProto(const v1::ProcessResponse& response) {
  BackendOutput output;
  output.queries = response.queries();
  output.candidates = response.candidates();
  for (const v1::LoopPair& pair : response.accepted()) {
    output.accepted.push_back({pair.query_id(), pair.match_id(), pair.flow_distance(), pair.rotation_deg(),
                               pair.forward_mean_weight(), pair.backward_mean_weight()});
  }
  if (response.has_pgba()) {
    const v1::PgbaRun& run = response.pgba();
    output.pgba = BackendPgba{run.keyframes(),
                              run.loop_edges(),
                              run.factors(),
                              run.reprojection_cost_before(),
                              run.reprojection_cost_after(),
                              run.iterations(),
                              run.seconds()};
  }
  if (response.correction_ids_size() != response.corrections_size()) {
    return absl::InvalidArgumentError("ProcessResponse: correction ids and corrections differ in length");
  }
  for (int k = 0; k < response.corrections_size(); ++k) {
    absl::StatusOr<Sim3d> correction = wire::FromProto(response.corrections(k));
    if (!correction.ok()) return correction.status();
    output.correction_ids.push_back(response.correction_ids(k));
    output.corrections.push_back(*correction);
  }
  output.wants_edges = response.wants_edges();
  return output;
}

}  // namespace hislam::services
