// Starts a service executable as a child process for the end-to-end tests and reads the `listening <port>`
// line it prints once it serves; SIGTERM and waits on Terminate() or destruction.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

extern char** environ;

namespace hislam::testing {

class ServiceProcess {
 public:
  // argv[0] is the executable; stderr goes to log_path.
  static absl::StatusOr<std::unique_ptr<ServiceProcess>> Start(const std::vector<std::string>& argv,
                                                               const std::string& log_path,
                                                               double timeout_seconds = 120.0) {
    int out[2];
    if (pipe(out) != 0) return absl::InternalError("pipe failed");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    auto process = std::unique_ptr<ServiceProcess>(new ServiceProcess());
    const int spawned = posix_spawn(&process->pid_, argv[0].c_str(), &actions, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    if (spawned != 0) {
      close(out[0]);
      return absl::InternalError("cannot start " + argv[0]);
    }
    process->stdout_fd_ = out[0];
    // Read until "listening <port>\n".
    std::string text;
    const auto end =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int>(timeout_seconds * 1e3));
    while (std::chrono::steady_clock::now() < end) {
      pollfd fd{process->stdout_fd_, POLLIN, 0};
      if (poll(&fd, 1, 100) <= 0) continue;
      char buffer[256];
      const ssize_t n = read(process->stdout_fd_, buffer, sizeof(buffer));
      if (n <= 0) break;
      text.append(buffer, n);
      const size_t at = text.find("listening ");
      const size_t newline = at == std::string::npos ? std::string::npos : text.find('\n', at);
      if (newline != std::string::npos) {
        if (!absl::SimpleAtoi(text.substr(at + 10, newline - at - 10), &process->port_)) break;
        return process;
      }
    }
    return absl::DeadlineExceededError(absl::StrCat(argv[0], " did not report its port; see ", log_path));
  }

  ~ServiceProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (stdout_fd_ >= 0) close(stdout_fd_);
  }

  int port() const { return port_; }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  bool running() const { return pid_ > 0 && waitpid(pid_, nullptr, WNOHANG) == 0; }

  // SIGTERM, then the exit status (-1 when killed by a signal or not exited within timeout_seconds).
  int Terminate(double timeout_seconds = 30.0) {
    if (pid_ <= 0) return -1;
    kill(pid_, SIGTERM);
    const auto end =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int>(timeout_seconds * 1e3));
    int status = 0;
    while (std::chrono::steady_clock::now() < end) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      usleep(50000);
    }
    return -1;
  }

 private:
  ServiceProcess() = default;
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  int port_ = 0;
};

}  // namespace hislam::testing
