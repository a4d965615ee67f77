// hislam_backend: the loop-closure backend service (hislam.v1.Backend). Prints `listening <port>` once it
// serves.
#include <cstdio>

#include "services/backend/backend_service.h"
#include "services/common/service_flags.h"

int main(int argc, char** argv) {
  using namespace hislam::services;
  CLI::App app(
      "hislam_backend: loop detection and Sim(3) pose-graph BA for every tracker session, as a gRPC service");
  CommonFlags flags;
  AddCommonFlags(app, &flags);
  BackendServiceOptions options;
  app.add_option("--max-sessions", options.max_sessions, "sessions held at once");
  app.add_option("--idle-timeout-seconds", options.idle_timeout_seconds,
                 "close sessions without a call this long");
  CLI11_PARSE(app, argc, argv);
  absl::StatusOr<std::string> token = LoadToken(flags.token_file, flags.token_env);
  if (!token.ok()) {
    std::fprintf(stderr, "hislam_backend: %s\n", token.status().ToString().c_str());
    return 2;
  }
  options.token = *token;
  options.config_paths = flags.config_paths;
  options.device = flags.device;
  InstallTerminationHandlers();
  BackendService service(options);
  absl::StatusOr<std::unique_ptr<ServiceServer>> server =
      ServiceServer::Start("hislam_backend", flags.listen, flags.tls, {&service});
  if (!server.ok()) {
    std::fprintf(stderr, "hislam_backend: %s\n", server.status().ToString().c_str());
    return 1;
  }
  (*server)->SetServing(true);
  std::printf("listening %d\n", (*server)->port());
  std::fflush(stdout);
  LogEvent("hislam_backend", "serving",
           {{"port", std::to_string((*server)->port())}, {"device", flags.device}});
  (*server)->WaitForTerminationAndDrain(flags.drain_seconds);
  return 0;
}
