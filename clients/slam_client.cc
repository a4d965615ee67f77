#include "clients/slam_client.h"

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/core/timer.h"
#include "proto/wire/channel.h"
#include "proto/wire/convert.h"
#include "proto/wire/mesh_chunks.h"

namespace hislam::client {
namespace {

absl::Status FromGrpc(const grpc::Status& status, const std::string& what) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      absl::StrCat(what, ": ", status.error_message()));
}

}  // namespace

absl::StatusOr<std::unique_ptr<SlamClient>> SlamClient::Create(const ClientOptions& options) {
  if (options.address.empty()) return absl::InvalidArgumentError("the server address is required");
  auto client = std::unique_ptr<SlamClient>(new SlamClient());
  client->options_ = options;
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
      wire::MakeChannel(options.address, options.root_certificates);
  if (!channel.ok()) return channel.status();
  client->channel_ = *std::move(channel);
  client->slam_ = v1::Slam::NewStub(client->channel_);
  client->health_ = grpc::health::v1::Health::NewStub(client->channel_);
  return client;
}

void SlamClient::Prepare(grpc::ClientContext* context) const {
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options_.deadline_seconds * 1e3)));
}

absl::StatusOr<SessionInfo> SlamClient::CreateSession(const CameraCalibration& calibration,
                                                      const std::string& config_overrides,
                                                      std::optional<bool> loop_closure) {
  grpc::ClientContext context;
  Prepare(&context);
  v1::CreateSessionRequest request;
  *request.mutable_calibration() = wire::ToProto(calibration);
  request.set_config_overrides(config_overrides);
  if (loop_closure.has_value()) request.set_loop_closure(*loop_closure);
  v1::CreateSessionResponse response;
  if (absl::Status s = FromGrpc(slam_->CreateSession(&context, request, &response), "CreateSession"); !s.ok())
    return s;
  SessionInfo info;
  info.session_id = response.session_id();
  absl::StatusOr<CameraCalibration> tracking = wire::FromProto(response.tracking_calibration());
  if (!tracking.ok()) return tracking.status();
  info.tracking_calibration = *tracking;
  return info;
}

absl::Status SlamClient::CloseSession(const std::string& session_id) {
  grpc::ClientContext context;
  Prepare(&context);
  v1::CloseSessionRequest request;
  request.set_session_id(session_id);
  v1::CloseSessionResponse response;
  return FromGrpc(slam_->CloseSession(&context, request, &response), "CloseSession");
}

absl::StatusOr<StreamSummary> SlamClient::StreamFrames(const std::string& session_id, DatasetReader& reader,
                                                       const StreamOptions& options) {
  grpc::ClientContext context;
  if (!options_.token.empty()) context.AddMetadata("authorization", "Bearer " + options_.token);
  auto stream = slam_->StreamFrames(&context);
  StreamSummary summary;
  std::mutex mutex;
  std::condition_variable answered;
  std::map<int64_t, std::chrono::steady_clock::time_point> sent_at;  // by frame index
  int64_t in_flight = 0;
  bool reader_done = false;
  absl::Status write_error;
  const int64_t total = reader.NumFrames().value_or(-1);
  using Clock = std::chrono::steady_clock;
  Clock::time_point first_sent, last_answered;

  // Writer: decode, encode as JPEG, send; respects the in-flight window (or the native rate).
  std::thread writer([&] {
    double encode_ms = 0.0;
    std::optional<int64_t> first_timestamp;
    Clock::time_point start = Clock::now();
    while (true) {
      absl::StatusOr<std::optional<Frame>> next = reader.Next();
      if (!next.ok()) {
        std::lock_guard<std::mutex> lock(mutex);
        write_error = next.status();
        break;
      }
      if (!next->has_value()) break;
      Frame& frame = **next;
      if (options.native_rate) {
        if (!first_timestamp.has_value()) first_timestamp = frame.timestamp_ns;
        std::this_thread::sleep_until(start +
                                      std::chrono::nanoseconds(frame.timestamp_ns - *first_timestamp));
      } else {
        if (options.max_frames_per_second > 0.0) {  // stay below the server's per-session rate limit
          std::this_thread::sleep_until(
              start + std::chrono::microseconds(
                          static_cast<int64_t>(summary.frames_sent * 1e6 / options.max_frames_per_second)));
        }
        std::unique_lock<std::mutex> lock(mutex);
        answered.wait(lock, [&] { return in_flight < options.max_in_flight || reader_done; });
        if (reader_done) break;
      }
      Timer encode;
      v1::FrameRequest request;
      request.set_session_id(session_id);
      v1::Frame* wire_frame = request.mutable_frame();
      wire_frame->set_index(frame.index);
      wire_frame->set_timestamp_ns(frame.timestamp_ns);
      wire::ImageEncodeOptions encoding;
      encoding.format = options.image_format;
      encoding.jpeg_quality = options.jpeg_quality;
      absl::StatusOr<v1::EncodedImage> image = wire::ToProto(frame.rgb, encoding);
      if (!image.ok()) {
        std::lock_guard<std::mutex> lock(mutex);
        write_error = image.status();
        break;
      }
      *wire_frame->mutable_image() = *std::move(image);
      encode_ms += encode.ElapsedMilliseconds();
      {
        std::lock_guard<std::mutex> lock(mutex);
        const Clock::time_point now = Clock::now();
        if (summary.frames_sent == 0) first_sent = now;
        sent_at[frame.index] = now;
        ++in_flight;
        ++summary.frames_sent;
        summary.mean_encode_ms = encode_ms / summary.frames_sent;
      }
      if (!stream->Write(request)) break;  // the server ended the stream: its status tells why
    }
    // A client-side error cancels the call: WritesDone would tell the server the sequence is complete, and
    // it would finish it for good.
    bool failed;
    {
      std::lock_guard<std::mutex> lock(mutex);
      failed = !write_error.ok();
    }
    if (failed) {
      context.TryCancel();
    } else {
      v1::FrameRequest end;
      end.set_session_id(session_id);
      end.set_end_of_sequence(true);
      if (summary.frames_sent > 0) stream->Write(end);
      stream->WritesDone();
    }
  });

  v1::FrameResponse response;
  double round_trip_ms = 0.0, server_ms = 0.0;
  bool finished = false;
  while (stream->Read(&response)) {
    if (response.finished()) {
      finished = true;
      summary.keyframes = response.num_keyframes();
      summary.map_version = response.map_version();
      break;
    }
    std::lock_guard<std::mutex> lock(mutex);
    const Clock::time_point now = Clock::now();
    auto it = sent_at.find(response.frame_index());
    if (it != sent_at.end()) {
      round_trip_ms += std::chrono::duration<double, std::milli>(now - it->second).count();
      sent_at.erase(it);
    }
    server_ms += response.server_milliseconds();
    --in_flight;
    ++summary.frames_answered;
    last_answered = now;
    if (!response.error().empty()) {
      ++summary.frames_rejected;
      if (summary.first_error.empty()) summary.first_error = response.error();
    }
    summary.keyframes = response.num_keyframes();
    summary.map_version = response.map_version();
    answered.notify_all();
    if (options.progress) options.progress(summary.frames_answered, total);
  }
  {
    std::lock_guard<std::mutex> lock(mutex);
    reader_done = true;
  }
  answered.notify_all();
  writer.join();
  const grpc::Status status = stream->Finish();
  if (!write_error.ok()) return write_error;
  if (absl::Status s = FromGrpc(status, "StreamFrames"); !s.ok()) return s;
  if (!finished && summary.frames_sent > 0) {
    return absl::DataLossError("StreamFrames: the server closed the stream before finishing");
  }
  const Clock::time_point end = Clock::now();
  if (summary.frames_answered > 0) {
    summary.mean_round_trip_ms = round_trip_ms / summary.frames_answered;
    summary.mean_server_ms = server_ms / summary.frames_answered;
    summary.stream_seconds = std::chrono::duration<double>(last_answered - first_sent).count();
    summary.finish_seconds = std::chrono::duration<double>(end - last_answered).count();
  }
  return summary;
}

absl::StatusOr<Trajectory> SlamClient::GetTrajectory(const std::string& session_id, bool keyframes_only,
                                                     bool* final) {
  grpc::ClientContext context;
  Prepare(&context);
  v1::GetTrajectoryRequest request;
  request.set_session_id(session_id);
  request.set_keyframes_only(keyframes_only);
  v1::GetTrajectoryResponse response;
  if (absl::Status s = FromGrpc(slam_->GetTrajectory(&context, request, &response), "GetTrajectory"); !s.ok())
    return s;
  if (final != nullptr) *final = response.final();
  return wire::FromProto(response.trajectory());
}

absl::StatusOr<std::optional<TriangleMesh>> SlamClient::GetMesh(const std::string& session_id,
                                                                std::optional<int64_t> newer_than,
                                                                int64_t* version) {
  grpc::ClientContext context;
  Prepare(&context);
  v1::GetMeshRequest request;
  request.set_session_id(session_id);
  if (newer_than.has_value()) request.set_newer_than(*newer_than);
  std::unique_ptr<grpc::ClientReader<v1::MeshChunk>> reader = slam_->GetMesh(&context, request);
  wire::MeshAssembler assembler;
  v1::MeshChunk chunk;
  bool any = false;
  absl::Status assembled;
  while (reader->Read(&chunk)) {
    any = true;
    if (assembled.ok()) assembled = assembler.Add(chunk);
  }
  if (absl::Status s = FromGrpc(reader->Finish(), "GetMesh"); !s.ok()) return s;
  if (!assembled.ok()) return assembled;
  if (!any) {
    if (newer_than.has_value()) return std::optional<TriangleMesh>();
    return absl::DataLossError("GetMesh: the server sent no chunk");
  }
  if (version != nullptr) *version = assembler.mesh_version();
  absl::StatusOr<TriangleMesh> mesh = assembler.Finish();
  if (!mesh.ok()) return mesh.status();
  return std::optional<TriangleMesh>(*std::move(mesh));
}

absl::StatusOr<std::string> SlamClient::Health(const std::string& service) {
  grpc::ClientContext context;
  Prepare(&context);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  if (absl::Status s = FromGrpc(health_->Check(&context, request, &response), "Health/Check"); !s.ok())
    return s;
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

}  // namespace hislam::client
