#include "proto/wire/channel.h"

#include <fstream>
#include <sstream>

#include "absl/status/status.h"

namespace hislam::wire {

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                           const std::string& root_certificates_pem_file,
                                                           const std::string& tls_server_name) {
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(kMaxMessageBytes);
  arguments.SetMaxSendMessageSize(kMaxMessageBytes);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!root_certificates_pem_file.empty()) {
    std::ifstream in(root_certificates_pem_file, std::ios::binary);
    if (!in) return absl::NotFoundError("cannot read " + root_certificates_pem_file);
    std::stringstream pem;
    pem << in.rdbuf();
    // Empty roots would make gRPC fall back to the system's roots silently (also for a folder's path).
    if (in.bad() || pem.str().empty()) {
      return absl::InvalidArgumentError(root_certificates_pem_file + " holds no PEM certificates");
    }
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = pem.str();
    credentials = grpc::SslCredentials(ssl);
    if (!tls_server_name.empty()) arguments.SetSslTargetNameOverride(tls_server_name);
  }
  return grpc::CreateCustomChannel(address, credentials, arguments);
}

}  // namespace hislam::wire
