// hislam_tracker: the public SLAM service (hislam.v1.Slam). Sessions track on this process; their maps live
// on the mapper service (--mapper). Prints `listening <port>` once it serves.
#include <chrono>
#include <cstdio>
#include <thread>

#include "common/core/allocator.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/service_flags.h"
#include "services/tracker/tracker_service.h"

namespace {

// Waits until the peer's health service answers SERVING.
bool WaitForPeer(const std::shared_ptr<grpc::Channel>& channel, double seconds) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  const auto end =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int64_t>(seconds * 1e3));
  while (std::chrono::steady_clock::now() < end && !hislam::services::TerminationRequested()) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    if (health->Check(&context, request, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  using namespace hislam::services;
  CLI::App app("hislam_tracker: camera tracking, loop closure and sessions behind the public SLAM API");
  CommonFlags flags;
  AddCommonFlags(app, &flags);
  TrackerServiceOptions options;
  std::string mapper_address, mapper_token_file, backend_address, prior_model_path;
  double peer_wait_seconds = 60.0;
  app.add_option("--mapper", mapper_address, "the mapper service, host:port (none: sessions have no map)");
  app.add_option("--mapper-token-file", mapper_token_file,
                 "token for the mapper and the backend (default: this service's)");
  app.add_option("--backend", backend_address,
                 "the loop-closure backend service, host:port (none: loop closure runs in this process)");
  app.add_option("--peer-wait-seconds", peer_wait_seconds, "how long to wait for the mapper to serve");
  app.add_option("--max-sessions", options.max_sessions, "sessions at once");
  app.add_option("--max-fps", options.max_frames_per_second, "frames per second per session");
  int64_t max_session_memory_mb = options.max_session_memory_bytes >> 20;
  app.add_option("--max-session-memory-mb", max_session_memory_mb, "host memory per session");
  app.add_option("--idle-timeout-seconds", options.idle_timeout_seconds, "close sessions idle this long");
  app.add_option("--prior-model", prior_model_path,
                 "TorchScript depth/normal prior network run on every keyframe (README: exporting Omnidata); "
                 "its input settings are the YAML's prior_model_* keys");
  CLI11_PARSE(app, argc, argv);
  auto fail = [](const absl::Status& status) {
    std::fprintf(stderr, "hislam_tracker: %s\n", status.ToString().c_str());
    return 2;
  };
  absl::StatusOr<std::string> token = LoadToken(flags.token_file, flags.token_env);
  if (!token.ok()) return fail(token.status());
  options.token = *token;
  options.mapper_token = *token;
  if (!mapper_token_file.empty()) {
    absl::StatusOr<std::string> mapper_token = LoadToken(mapper_token_file, "");
    if (!mapper_token.ok()) return fail(mapper_token.status());
    options.mapper_token = *mapper_token;
  }
  options.backend_token = options.mapper_token;
  options.max_session_memory_bytes = max_session_memory_mb << 20;
  options.config_paths = flags.config_paths;
  options.device = flags.device;
  if (!prior_model_path.empty()) {
    absl::StatusOr<std::shared_ptr<hislam::PriorModel>> model =
        hislam::LoadSessionPriorModel(prior_model_path, flags.config_paths, flags.device);
    if (!model.ok()) return fail(model.status());
    options.prior_model = *std::move(model);
  }
  InstallTerminationHandlers();
  std::shared_ptr<grpc::Channel> mapper_channel;
  if (!mapper_address.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = MakeChannel(mapper_address, flags.tls);
    if (!channel.ok()) return fail(channel.status());
    mapper_channel = *channel;
    options.mapper = hislam::v1::Mapper::NewStub(mapper_channel);
  }
  std::shared_ptr<grpc::Channel> backend_channel;
  if (!backend_address.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = MakeChannel(backend_address, flags.tls);
    if (!channel.ok()) return fail(channel.status());
    backend_channel = *channel;
    options.backend = hislam::v1::Backend::NewStub(backend_channel);
  }
  TrackerService service(options);
  absl::StatusOr<std::unique_ptr<ServiceServer>> server =
      ServiceServer::Start("hislam_tracker", flags.listen, flags.tls, {&service});
  if (!server.ok()) return fail(server.status());
  std::printf("listening %d\n", (*server)->port());
  std::fflush(stdout);
  // NOT_SERVING until the mapper and the backend serve: a session created before would fail.
  const bool mapper_ready = mapper_channel == nullptr || WaitForPeer(mapper_channel, peer_wait_seconds);
  const bool backend_ready = backend_channel == nullptr || WaitForPeer(backend_channel, peer_wait_seconds);
  if (!mapper_ready || !backend_ready) {
    LogEvent("hislam_tracker", "peer_unavailable",
             {{"mapper", mapper_ready ? "ok" : mapper_address},
              {"backend", backend_ready ? "ok" : backend_address}});
  } else {
    (*server)->SetServing(true);
    LogEvent("hislam_tracker", "serving",
             {{"port", std::to_string((*server)->port())},
              {"device", flags.device},
              {"mapper", mapper_address},
              {"backend", backend_address.empty() ? "in-process" : backend_address},
              {"prior_model", prior_model_path.empty() ? "none" : prior_model_path}});
  }
  (*server)->WaitForTerminationAndDrain(flags.drain_seconds);
  return 0;
}
