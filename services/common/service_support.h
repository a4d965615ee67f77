// What every HI-SLAM service process shares: absl::Status to gRPC status mapping, bearer-token
// authentication, server construction (health, reflection, message limits, TLS), structured logs and the
// SIGTERM drain. No SLAM code here: services/<name>/ adapts common/ to its gRPC API.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "proto/wire/channel.h"

namespace hislam::services {

// Monotonic clock in nanoseconds (idle timeouts, rate limits).
int64_t SteadyNowNs();

// gRPC status codes have the same numbers as absl's.
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

// Largest message a service accepts or sends (64 MiB, wire::kMaxMessageBytes, the clients' limit too): a
// tracker-to-mapper update with a few new keyframes stays below it.
using wire::kMaxMessageBytes;

// The bearer token of a deployment: from a file (first line, whitespace trimmed) or an environment
// variable. Empty means authentication is off.
absl::StatusOr<std::string> LoadToken(const std::string& token_file, const std::string& environment_variable);

// UNAUTHENTICATED unless the call carries `authorization: Bearer <token>` (compared in constant time);
// OK when `token` is empty.
grpc::Status CheckToken(const grpc::ServerContext& context, const std::string& token);
// Adds the token to an outgoing call (nothing when empty).
void AddToken(grpc::ClientContext* context, const std::string& token);

struct TlsFiles {
  std::string certificate;  // PEM; with `key`, the server uses TLS
  std::string key;
  std::string root_certificates;  // PEM; a client verifies the server with it (TLS when set)
};

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFiles& tls);
// wire::MakeChannel with the TLS roots of `tls`.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address, const TlsFiles& tls);

// One JSON object per line on stderr: {"time": ..., "service": ..., "event": ..., <fields>}.
void LogEvent(const std::string& service, const std::string& event,
              const std::map<std::string, std::string>& fields = {});

// A running server: built with health checking (grpc.health.v1, NOT_SERVING until SetServing(true)) and
// reflection, message limits of kMaxMessageBytes, bound to `address` ("host:port"; port 0 picks one).
class ServiceServer {
 public:
  static absl::StatusOr<std::unique_ptr<ServiceServer>> Start(const std::string& service_name,
                                                              const std::string& address, const TlsFiles& tls,
                                                              const std::vector<grpc::Service*>& services);
  int port() const { return port_; }
  void SetServing(bool serving);
  // Blocks until SIGTERM or SIGINT, then drains: NOT_SERVING, refuses new calls, waits up to
  // drain_seconds for calls in flight, stops.
  void WaitForTerminationAndDrain(double drain_seconds);

 private:
  std::string name_;
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

// Installs SIGTERM / SIGINT handlers that set the flag ServiceServer waits on.
void InstallTerminationHandlers();
bool TerminationRequested();

}  // namespace hislam::services
