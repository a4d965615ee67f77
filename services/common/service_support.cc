#include "services/common/service_support.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace hislam::services {
namespace {

std::atomic<bool> g_termination{false};

void OnSignal(int) { g_termination.store(true); }

std::string JsonEscape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += absl::StrFormat("\\u%04x", static_cast<int>(c));
    } else {
      out += c;
    }
  }
  return out;
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError("cannot read " + path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

}  // namespace

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

absl::StatusOr<std::string> LoadToken(const std::string& token_file,
                                      const std::string& environment_variable) {
  std::string token;
  if (!token_file.empty()) {
    absl::StatusOr<std::string> text = ReadFile(token_file);
    if (!text.ok())
      return absl::InvalidArgumentError("--token-file: " + std::string(text.status().message()));
    token = std::string(absl::StripAsciiWhitespace(text->substr(0, text->find('\n'))));
    // An empty file is a provisioning mistake, not a request to switch authentication off.
    if (token.empty()) return absl::InvalidArgumentError("--token-file " + token_file + " is empty");
  } else if (const char* value = std::getenv(environment_variable.c_str()); value != nullptr) {
    token = value;
  }
  return std::string(absl::StripAsciiWhitespace(token));
}

grpc::Status CheckToken(const grpc::ServerContext& context, const std::string& token) {
  if (token.empty()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing bearer token");
  const std::string given(it->second.data(), it->second.size());
  const std::string expected = "Bearer " + token;
  // Constant time in the token's length: the comparison does not stop at the first difference.
  unsigned difference = given.size() != expected.size() ? 1u : 0u;
  for (size_t i = 0; i < expected.size(); ++i) {
    difference |= static_cast<unsigned>(expected[i]) ^ static_cast<unsigned>(i < given.size() ? given[i] : 0);
  }
  if (difference != 0) return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "invalid bearer token");
  return grpc::Status::OK;
}

void AddToken(grpc::ClientContext* context, const std::string& token) {
  if (!token.empty()) context->AddMetadata("authorization", "Bearer " + token);
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFiles& tls) {
  if (tls.certificate.empty() && tls.key.empty()) return grpc::InsecureServerCredentials();
  if (tls.certificate.empty() || tls.key.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  absl::StatusOr<std::string> certificate = ReadFile(tls.certificate);
  if (!certificate.ok()) return certificate.status();
  absl::StatusOr<std::string> key = ReadFile(tls.key);
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions options;
  options.pem_key_cert_pairs.push_back({*key, *certificate});
  return grpc::SslServerCredentials(options);
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address, const TlsFiles& tls) {
  return wire::MakeChannel(address, tls.root_certificates);
}

void LogEvent(const std::string& service, const std::string& event,
              const std::map<std::string, std::string>& fields) {
  std::string line = absl::StrFormat("{\"time\": \"%s\", \"service\": \"%s\", \"event\": \"%s\"",
                                     absl::FormatTime(absl::RFC3339_full, absl::Now(), absl::UTCTimeZone()),
                                     JsonEscape(service), JsonEscape(event));
  for (const auto& [key, value] : fields) {
    absl::StrAppend(&line, ", \"", JsonEscape(key), "\": \"", JsonEscape(value), "\"");
  }
  line += "}\n";
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

void InstallTerminationHandlers() {
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
}

bool TerminationRequested() { return g_termination.load(); }

absl::StatusOr<std::unique_ptr<ServiceServer>> ServiceServer::Start(
    const std::string& service_name, const std::string& address, const TlsFiles& tls,
    const std::vector<grpc::Service*>& services) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials = MakeServerCredentials(tls);
  if (!credentials.ok()) return credentials.status();
  auto server = std::make_unique<ServiceServer>();
  server->name_ = service_name;
  grpc::ServerBuilder builder;
  builder.AddListeningPort(address, *credentials, &server->port_);
  builder.SetMaxReceiveMessageSize(kMaxMessageBytes);
  builder.SetMaxSendMessageSize(kMaxMessageBytes);
  // Keepalive: a peer that vanished without closing its connection (an edge device losing its network) is
  // noticed within a minute, which ends its calls and frees its session for the idle timeout.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  for (grpc::Service* service : services) builder.RegisterService(service);
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr || server->port_ == 0) {
    return absl::UnavailableError(absl::StrCat(service_name, ": cannot listen on ", address));
  }
  server->SetServing(false);
  return server;
}

void ServiceServer::SetServing(bool serving) {
  grpc::HealthCheckServiceInterface* health = server_->GetHealthCheckService();
  if (health != nullptr) health->SetServingStatus(serving);
}

void ServiceServer::WaitForTerminationAndDrain(double drain_seconds) {
  while (!TerminationRequested()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  LogEvent(name_, "draining", {{"drain_seconds", absl::StrCat(drain_seconds)}});
  SetServing(false);
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(drain_seconds * 1000)));
  server_->Wait();
  LogEvent(name_, "stopped");
}

}  // namespace hislam::services
