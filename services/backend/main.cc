// hislam_backend: the loop-closure backend service (hislam.v1.Backend). Prints `listening <port>` once it
// serves.
#include "common/core/allocator.h"
#include "services/backend/backend_service.h"
#include "services/common/service_flags.h"

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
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
  options.token = TokenOrExit("hislam_backend", flags);
  options.config_paths = flags.config_paths;
  options.device = flags.device;
  InstallTerminationHandlers();
  BackendService service(options);
  return ServeUntilTerminated("hislam_backend", flags, &service);
}
