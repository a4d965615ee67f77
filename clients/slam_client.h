// A client of the public SLAM API (proto/hislam/v1/slam_service.proto): sessions, frame streaming from
// any dataset reader (JPEG-encoded here), trajectory and mesh download, health checks. Used by
// hislam_client and by the end-to-end tests; talks to services only.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/datasets/dataset_reader.h"
#include "common/io/mesh.h"
#include "common/io/trajectory.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "hislam/v1/slam_service.grpc.pb.h"

namespace hislam::client {

struct ClientOptions {
  std::string address;             // host:port of hislam_tracker
  std::string token;               // bearer token; empty: none
  std::string root_certificates;   // PEM file: TLS, verifying the server with it
  double deadline_seconds = 60.0;  // unary calls
};

struct SessionInfo {
  std::string session_id;
  CameraCalibration tracking_calibration;
};

struct StreamOptions {
  bool native_rate = false;  // send at the dataset's timestamps; otherwise as fast as the server answers
  // How frames travel: JPEG (default, about 10x smaller than raw), PNG (lossless) or raw RGB.
  v1::ImageFormat image_format = v1::IMAGE_FORMAT_JPEG;
  int jpeg_quality = 90;
  // At most this many frames sent and not yet answered (the stream's flow control when not at native rate).
  int max_in_flight = 4;
  // Not at native rate: at most this many frames per second (the server refuses a session that exceeds its
  // --max-fps, 120 by default). 0: no pacing.
  double max_frames_per_second = 100.0;
  // Called after each answered frame with (answered, total or -1 when unknown).
  std::function<void(int64_t, int64_t)> progress;
};

struct StreamSummary {
  int64_t frames_sent = 0;
  int64_t frames_answered = 0;
  int64_t frames_rejected = 0;  // answered with an error
  int64_t keyframes = 0;
  int64_t map_version = 0;
  double stream_seconds = 0.0;      // first frame sent to last frame answered
  double finish_seconds = 0.0;      // last frame answered to the finished message
  double mean_round_trip_ms = 0.0;  // frame sent -> its answer received
  double mean_server_ms = 0.0;      // the server's own time per frame
  double mean_encode_ms = 0.0;      // JPEG encoding on the client
  std::string first_error;
};

class SlamClient {
 public:
  static absl::StatusOr<std::unique_ptr<SlamClient>> Create(const ClientOptions& options);

  absl::StatusOr<SessionInfo> CreateSession(const CameraCalibration& calibration,
                                            const std::string& config_overrides = "",
                                            std::optional<bool> loop_closure = std::nullopt);
  absl::Status CloseSession(const std::string& session_id);
  // Streams every frame of `reader` and waits for the finished message. A reader or encoder error cancels
  // the call (the session stays open, unfinished) and is returned.
  absl::StatusOr<StreamSummary> StreamFrames(const std::string& session_id, DatasetReader& reader,
                                             const StreamOptions& options);
  absl::StatusOr<Trajectory> GetTrajectory(const std::string& session_id, bool keyframes_only,
                                           bool* final = nullptr);
  // nullopt when newer_than is given and the server has nothing newer.
  absl::StatusOr<std::optional<TriangleMesh>> GetMesh(const std::string& session_id,
                                                      std::optional<int64_t> newer_than = std::nullopt,
                                                      int64_t* version = nullptr);
  // grpc.health.v1 status of `service` ("" = the server): SERVING, NOT_SERVING, ...
  absl::StatusOr<std::string> Health(const std::string& service = "");

 private:
  void Prepare(grpc::ClientContext* context) const;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Slam::Stub> slam_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

}  // namespace hislam::client
