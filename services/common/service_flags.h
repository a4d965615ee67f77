// Command-line flags every service executable shares (CLI11), and their use.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "services/common/service_support.h"

namespace hislam::services {

struct CommonFlags {
  std::string listen = "127.0.0.1:0";  // host:port; port 0 picks a free one (printed as `listening <port>`)
  std::string device = "cpu";
  std::vector<std::string> config_paths;
  std::string token_file;
  std::string token_env = "HISLAM_TOKEN";
  TlsFiles tls;
  double drain_seconds = 10.0;
};

inline void AddCommonFlags(CLI::App& app, CommonFlags* flags) {
  app.add_option("--listen", flags->listen, "address to listen on, host:port (port 0: any free port)");
  app.add_option("--device", flags->device, "cpu, cuda or cuda:N");
  app.add_option("--config", flags->config_paths, "YAML configuration (repeatable, later files override)");
  app.add_option("--token-file", flags->token_file, "file whose first line is the bearer token");
  app.add_option("--token-env", flags->token_env, "environment variable with the token (when no file)");
  app.add_option("--tls-cert", flags->tls.certificate, "PEM certificate: serve TLS (with --tls-key)");
  app.add_option("--tls-key", flags->tls.key, "PEM private key");
  app.add_option("--tls-roots", flags->tls.root_certificates, "PEM roots to verify peer services with");
  app.add_option("--drain-seconds", flags->drain_seconds, "on SIGTERM, wait this long for calls in flight");
}

// The main() of a service that serves as soon as it listens (the mapper, the backend): starts the server with
// `service`, prints `listening <port>`, serves until SIGTERM, drains. Returns the process exit code.
inline int ServeUntilTerminated(const std::string& name, const CommonFlags& flags, grpc::Service* service) {
  absl::StatusOr<std::unique_ptr<ServiceServer>> server =
      ServiceServer::Start(name, flags.listen, flags.tls, {service});
  if (!server.ok()) {
    std::fprintf(stderr, "%s: %s\n", name.c_str(), server.status().ToString().c_str());
    return 1;
  }
  (*server)->SetServing(true);
  std::printf("listening %d\n", (*server)->port());
  std::fflush(stdout);
  LogEvent(name, "serving", {{"port", std::to_string((*server)->port())}, {"device", flags.device}});
  (*server)->WaitForTerminationAndDrain(flags.drain_seconds);
  return 0;
}

// The token from --token-file / --token-env; exits the process (code 2) with a message when unreadable.
inline std::string TokenOrExit(const std::string& name, const CommonFlags& flags) {
  absl::StatusOr<std::string> token = LoadToken(flags.token_file, flags.token_env);
  if (!token.ok()) {
    std::fprintf(stderr, "%s: %s\n", name.c_str(), token.status().ToString().c_str());
    std::exit(2);
  }
  return *token;
}

}  // namespace hislam::services
