// hislam_mapper: the neural-mapper service (hislam.v1.Mapper). Prints `listening <port>` once it serves.
#include "common/core/allocator.h"
#include "services/common/service_flags.h"
#include "services/mapper/mapper_service.h"

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  using namespace hislam::services;
  CLI::App app("hislam_mapper: the neural SDF map of every tracker session, as a gRPC service");
  CommonFlags flags;
  AddCommonFlags(app, &flags);
  MapperServiceOptions options;
  app.add_option("--max-sessions", options.max_sessions, "maps held at once");
  app.add_option("--idle-timeout-seconds", options.idle_timeout_seconds,
                 "close maps without a call this long");
  CLI11_PARSE(app, argc, argv);
  options.token = TokenOrExit("hislam_mapper", flags);
  options.config_paths = flags.config_paths;
  options.device = flags.device;
  InstallTerminationHandlers();
  MapperService service(options);
  return ServeUntilTerminated("hislam_mapper", flags, &service);
}
