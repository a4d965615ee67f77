// hislam_client: the thin client of a HI-SLAM deployment (it talks to hislam_tracker only).
//   run         streams a dataset, video file or camera (camera:N) at native rate or as fast as the server
//               answers, with a progress bar; writes traj_full.txt, traj_kf.txt (TUM), mesh.ply and
//               client_summary.json into --out (and mesh_latest.ply every --mesh-every seconds if asked)
//   mesh        pulls a session's mesh;  trajectory  pulls its trajectory;  health  checks a service
//   close       closes a session
// The token comes from --token-file or the HISLAM_TOKEN environment variable.
#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include "absl/strings/str_format.h"
#include "clients/slam_client.h"
#include "common/core/timer.h"
#include "common/datasets/dataset_factory.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"

namespace hislam::client {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "hislam_client: %s\n", status.ToString().c_str());
  return 1;
}

absl::StatusOr<std::string> ReadToken(const std::string& file) {
  std::string token;
  if (!file.empty()) {
    std::ifstream in(file);
    if (!in) return absl::NotFoundError("cannot read --token-file " + file);
    std::getline(in, token);
  } else if (const char* value = std::getenv("HISLAM_TOKEN"); value != nullptr) {
    token = value;
  }
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  return token;
}

void DrawProgress(int64_t done, int64_t total, double seconds) {
  const double fps = seconds > 0.0 ? done / seconds : 0.0;
  if (total > 0) {
    const int width = 40;
    const int filled = static_cast<int>(width * done / std::max<int64_t>(total, 1));
    std::fprintf(stderr, "\r[%s%s] %lld/%lld frames  %.1f fps", std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), static_cast<long long>(done),
                 static_cast<long long>(total), fps);
  } else {
    std::fprintf(stderr, "\r%lld frames  %.1f fps", static_cast<long long>(done), fps);
  }
  std::fflush(stderr);
}

}  // namespace
}  // namespace hislam::client

int main(int argc, char** argv) {
  using namespace hislam;
  using namespace hislam::client;
  CLI::App app("hislam_client: stream frames to a HI-SLAM deployment and pull its trajectory and mesh");
  app.require_subcommand(1);
  ClientOptions options;
  options.address = "127.0.0.1:50051";
  std::string token_file;
  app.add_option("--server", options.address, "hislam_tracker address, host:port");
  app.add_option("--token-file", token_file, "bearer token file (default: $HISLAM_TOKEN)");
  app.add_option("--tls-roots", options.root_certificates, "PEM roots: connect with TLS");

  CLI::App* run = app.add_subcommand("run", "stream a sequence, then pull the trajectory and the mesh");
  std::string dataset, format = "auto", calib, out_dir = "client_out", overrides_file, loop_closure;
  int64_t max_frames = -1;
  int stride = 1;
  bool native_rate = false, no_mesh = false, keep_session = false;
  int jpeg_quality = 90;
  double mesh_every = 0.0, max_fps = 100.0;
  run->add_option("--dataset", dataset, "dataset folder, video file, or camera:N")->required();
  run->add_option("--format", format, "auto, tum, replica, scannet, folder, video");
  run->add_option("--calib", calib, "calibration file fx fy cx cy [k1 k2 p1 p2 [k3]]");
  run->add_option("--max-frames", max_frames, "stop after this many frames");
  run->add_option("--stride", stride, "every stride-th frame");
  run->add_flag("--native-rate", native_rate,
                "send at the sequence's timestamps (default: as fast as served)");
  std::string image_format = "jpeg";
  run->add_option("--image-format", image_format, "jpeg (default), png (lossless) or raw");
  run->add_option("--jpeg-quality", jpeg_quality, "JPEG quality of the uploaded frames");
  run->add_option("--max-fps", max_fps,
                  "without --native-rate: at most this many frames per second (0: no limit)");
  run->add_option("--out", out_dir, "output folder");
  run->add_option("--config-overrides", overrides_file, "YAML file of per-session settings");
  run->add_option("--loop-closure", loop_closure, "on or off (default: the server's)");
  run->add_option("--mesh-every", mesh_every, "also pull the mesh every this many seconds while streaming");
  run->add_flag("--no-mesh", no_mesh, "do not pull the mesh at the end");
  run->add_flag("--keep-session", keep_session, "leave the session open at the end");

  std::string session_id, output;
  bool keyframes_only = false;
  CLI::App* mesh = app.add_subcommand("mesh", "pull a session's mesh (PLY)");
  mesh->add_option("--session", session_id)->required();
  mesh->add_option("--out", output, "PLY file")->required();
  CLI::App* trajectory = app.add_subcommand("trajectory", "pull a session's trajectory (TUM)");
  trajectory->add_option("--session", session_id)->required();
  trajectory->add_option("--out", output, "TUM file")->required();
  trajectory->add_flag("--keyframes", keyframes_only, "keyframes only");
  CLI::App* health = app.add_subcommand("health", "grpc.health.v1 check; exit 0 when SERVING");
  std::string service;
  health->add_option("--service", service, "service name (default: the server)");
  CLI::App* close = app.add_subcommand("close", "close a session");
  close->add_option("--session", session_id)->required();
  CLI11_PARSE(app, argc, argv);

  absl::StatusOr<std::string> token = ReadToken(token_file);
  if (!token.ok()) return Fail(token.status());
  options.token = *token;
  absl::StatusOr<std::unique_ptr<SlamClient>> client_or = SlamClient::Create(options);
  if (!client_or.ok()) return Fail(client_or.status());
  SlamClient& client = **client_or;

  if (health->parsed()) {
    absl::StatusOr<std::string> status = client.Health(service);
    if (!status.ok()) return Fail(status.status());
    std::printf("%s\n", status->c_str());
    return *status == "SERVING" ? 0 : 1;
  }
  if (close->parsed()) {
    if (absl::Status s = client.CloseSession(session_id); !s.ok()) return Fail(s);
    return 0;
  }
  if (mesh->parsed()) {
    int64_t version = 0;
    absl::StatusOr<std::optional<TriangleMesh>> pulled = client.GetMesh(session_id, std::nullopt, &version);
    if (!pulled.ok()) return Fail(pulled.status());
    if (absl::Status s = WritePly(output, **pulled); !s.ok()) return Fail(s);
    std::printf("mesh_version %lld faces %zu out %s\n", static_cast<long long>(version),
                (*pulled)->faces.size(), output.c_str());
    return 0;
  }
  if (trajectory->parsed()) {
    bool final = false;
    absl::StatusOr<Trajectory> poses = client.GetTrajectory(session_id, keyframes_only, &final);
    if (!poses.ok()) return Fail(poses.status());
    if (absl::Status s = WriteTumTrajectory(output, *poses); !s.ok()) return Fail(s);
    std::printf("poses %zu final %d out %s\n", poses->size(), final ? 1 : 0, output.c_str());
    return 0;
  }

  // run
  DatasetOptions dataset_options;
  dataset_options.calibration_path = calib;
  dataset_options.max_frames = max_frames;
  dataset_options.stride = stride;
  dataset_options.load_depth = false;  // monocular: the server takes images only
  dataset_options.load_ground_truth = false;
  absl::StatusOr<std::unique_ptr<DatasetReader>> reader =
      CreateDatasetReader(format, dataset, dataset_options);
  if (!reader.ok()) return Fail(reader.status());
  std::string overrides;
  if (!overrides_file.empty()) {
    std::ifstream in(overrides_file);
    if (!in) return Fail(absl::NotFoundError("cannot read " + overrides_file));
    overrides.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::optional<bool> loops;
  if (!loop_closure.empty()) loops = loop_closure == "on";
  absl::StatusOr<SessionInfo> session = client.CreateSession((*reader)->calibration(), overrides, loops);
  if (!session.ok()) return Fail(session.status());
  std::filesystem::create_directories(out_dir);
  std::fprintf(stderr, "session %s: %dx%d frames, tracked at %dx%d\n", session->session_id.c_str(),
               (*reader)->calibration().width, (*reader)->calibration().height,
               session->tracking_calibration.width, session->tracking_calibration.height);

  // Periodic mesh pulls beside the stream (only when the map has something newer).
  std::atomic<bool> streaming{true};
  std::thread mesh_puller;
  if (mesh_every > 0.0) {
    mesh_puller = std::thread([&] {
      int64_t version = 0;
      auto next = std::chrono::steady_clock::now();
      while (streaming.load()) {
        next += std::chrono::milliseconds(static_cast<int64_t>(mesh_every * 1e3));
        while (streaming.load() && std::chrono::steady_clock::now() < next)
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (!streaming.load()) break;
        int64_t pulled_version = version;
        absl::StatusOr<std::optional<TriangleMesh>> latest =
            client.GetMesh(session->session_id, version, &pulled_version);
        if (latest.ok() && latest->has_value()) {
          version = pulled_version;
          WritePly(out_dir + "/mesh_latest.ply", **latest).IgnoreError();
        }
      }
    });
  }
  Timer wall;
  StreamOptions stream_options;
  stream_options.native_rate = native_rate;
  stream_options.jpeg_quality = jpeg_quality;
  if (image_format == "png") {
    stream_options.image_format = v1::IMAGE_FORMAT_PNG;
  } else if (image_format == "raw") {
    stream_options.image_format = v1::IMAGE_FORMAT_RAW_RGB8;
  } else if (image_format != "jpeg") {
    return Fail(absl::InvalidArgumentError("--image-format must be jpeg, png or raw"));
  }
  stream_options.max_frames_per_second = max_fps;
  stream_options.progress = [&](int64_t done, int64_t total) {
    if (done % 5 == 0 || done == total) DrawProgress(done, total, wall.ElapsedSeconds());
  };
  absl::StatusOr<StreamSummary> summary = client.StreamFrames(session->session_id, **reader, stream_options);
  streaming.store(false);
  if (mesh_puller.joinable()) mesh_puller.join();
  std::fprintf(stderr, "\n");
  if (!summary.ok()) return Fail(summary.status());

  absl::StatusOr<Trajectory> full = client.GetTrajectory(session->session_id, false);
  if (!full.ok()) return Fail(full.status());
  if (absl::Status s = WriteTumTrajectory(out_dir + "/traj_full.txt", *full); !s.ok()) return Fail(s);
  absl::StatusOr<Trajectory> keyframes = client.GetTrajectory(session->session_id, true);
  if (!keyframes.ok()) return Fail(keyframes.status());
  if (absl::Status s = WriteTumTrajectory(out_dir + "/traj_kf.txt", *keyframes); !s.ok()) return Fail(s);
  int64_t mesh_version = -1;
  size_t mesh_faces = 0;
  if (!no_mesh) {
    absl::StatusOr<std::optional<TriangleMesh>> pulled =
        client.GetMesh(session->session_id, std::nullopt, &mesh_version);
    if (!pulled.ok()) return Fail(pulled.status());
    if (absl::Status s = WritePly(out_dir + "/mesh.ply", **pulled); !s.ok()) return Fail(s);
    mesh_faces = (*pulled)->faces.size();
  }
  if (!keep_session) {
    if (absl::Status s = client.CloseSession(session->session_id); !s.ok()) return Fail(s);
  }
  const double seconds = wall.ElapsedSeconds();
  std::ofstream json(out_dir + "/client_summary.json");
  json << absl::StrFormat(
      "{\n  \"session\": \"%s\",\n  \"frames\": %d,\n  \"frames_rejected\": %d,\n  \"keyframes\": %d,\n"
      "  \"stream_seconds\": %.3f,\n  \"stream_fps\": %.3f,\n  \"finish_seconds\": %.3f,\n"
      "  \"mean_round_trip_ms\": %.3f,\n  \"mean_server_ms\": %.3f,\n  \"mean_encode_ms\": %.3f,\n"
      "  \"mesh_version\": %d,\n  \"mesh_faces\": %d,\n  \"seconds\": %.3f\n}\n",
      session->session_id, summary->frames_answered, summary->frames_rejected, summary->keyframes,
      summary->stream_seconds,
      summary->stream_seconds > 0 ? summary->frames_answered / summary->stream_seconds : 0.0,
      summary->finish_seconds, summary->mean_round_trip_ms, summary->mean_server_ms, summary->mean_encode_ms,
      mesh_version, mesh_faces, seconds);
  if (!summary->first_error.empty())
    std::fprintf(stderr, "first rejected frame: %s\n", summary->first_error.c_str());
  std::printf(
      "client_frames %lld keyframes %lld seconds %.3f round_trip_ms %.2f server_ms %.2f mesh_faces %zu out "
      "%s\n",
      static_cast<long long>(summary->frames_answered), static_cast<long long>(summary->keyframes), seconds,
      summary->mean_round_trip_ms, summary->mean_server_ms, mesh_faces, out_dir.c_str());
  return 0;
}
