// hislam_healthcheck HOST:PORT [SERVICE] [--tls-ca PEM [--tls-server-name NAME]]: exits 0 when the service
// at HOST:PORT answers grpc.health.v1 SERVING within 3 s, 1 otherwise (also for an unreadable PEM file; 2,
// which Docker reserves, only for bad arguments), for container health checks and probes. With --tls-ca (or
// $HISLAM_TLS_CA) the check goes over TLS, verifying the server with that PEM file; --tls-server-name is the
// name the certificate carries when the probe dials another (e.g. 127.0.0.1).
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "proto/wire/channel.h"

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  const char* ca_from_environment = std::getenv("HISLAM_TLS_CA");
  std::string root_certificates = ca_from_environment != nullptr ? ca_from_environment : "";
  std::string server_name;
  for (int i = 1; i < argc; ++i) {
    const std::string argument = argv[i];
    if (argument == "--tls-ca" && i + 1 < argc) {
      root_certificates = argv[++i];
    } else if (argument == "--tls-server-name" && i + 1 < argc) {
      server_name = argv[++i];
    } else if (!argument.empty() && argument[0] == '-') {
      positional.clear();
      break;
    } else {
      positional.push_back(argument);
    }
  }
  if (positional.empty() || positional.size() > 2) {
    std::fprintf(stderr,
                 "usage: hislam_healthcheck HOST:PORT [SERVICE] [--tls-ca PEM [--tls-server-name NAME]]\n");
    return 2;
  }
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
      hislam::wire::MakeChannel(positional[0], root_certificates, server_name);
  if (!channel.ok()) {
    std::fprintf(stderr, "%s\n", channel.status().ToString().c_str());
    return 1;
  }
  auto stub = grpc::health::v1::Health::NewStub(*channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
  grpc::health::v1::HealthCheckRequest request;
  if (positional.size() == 2) request.set_service(positional[1]);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) {
    std::fprintf(stderr, "%s: %s\n", positional[0].c_str(), status.error_message().c_str());
    return 1;
  }
  std::printf("%s\n", grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status()).c_str());
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 1;
}
