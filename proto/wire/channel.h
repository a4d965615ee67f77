// Client channels to the project's services, for the services' own internal calls and for the clients:
// one message limit and one keepalive policy for every caller, TLS when root certificates are given.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace hislam::wire {

// Largest message either side sends or accepts: a raw 640x480 frame is 0.9 MiB and meshes go in chunks
// well below this, so only a broken or hostile peer reaches it.
inline constexpr int kMaxMessageBytes = 64 * 1024 * 1024;

// A channel to `address` ("host:port"). root_certificates_pem_file: PEM file to verify the server with
// (TLS); empty for a plaintext channel. tls_server_name: with TLS, the name the server's certificate must
// carry when it differs from the address's host (e.g. probes that dial 127.0.0.1); empty: the host.
// Keepalive pings every 30 s (10 s timeout, also without calls) notice a peer that went away while a
// stream waits for answers. NotFound when the file cannot be read, InvalidArgument when it is empty.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                           const std::string& root_certificates_pem_file,
                                                           const std::string& tls_server_name = "");

}  // namespace hislam::wire
