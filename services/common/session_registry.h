// The per-session entries of the internal services (hislam_mapper's maps, hislam_backend's loop-closure
// states) by session id: a limit on how many are held, and a reaper thread that closes entries without a
// call for longer than the idle timeout (their tracker went away). Entry needs an
// `std::atomic<int64_t> last_used_ns`. The tracker's own sessions have more rules (streams in progress,
// sessions being created) and keep their registry.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "services/common/service_support.h"

namespace hislam::services {

template <typename Entry>
class SessionRegistry {
 public:
  // service: the log's service name; kind: what an entry is, in messages and log events ("map", "backend").
  SessionRegistry(std::string service, std::string kind, int64_t max_sessions, double idle_timeout_seconds)
      : service_(std::move(service)),
        kind_(std::move(kind)),
        max_sessions_(max_sessions),
        idle_timeout_ns_(static_cast<int64_t>(idle_timeout_seconds * 1e9)),
        reaper_([this] { ReapIdle(); }) {}
  ~SessionRegistry() {
    stop_.store(true);
    reaper_.join();
  }
  SessionRegistry(const SessionRegistry&) = delete;
  SessionRegistry& operator=(const SessionRegistry&) = delete;

  // Whether an entry for `id` could be added now: ALREADY_EXISTS, RESOURCE_EXHAUSTED at the limit. Checked
  // before an expensive entry is built, and again by Insert.
  grpc::Status CheckRoom(const std::string& id, const std::string& method) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return CheckRoomLocked(id, method);
  }

  grpc::Status Insert(const std::string& id, std::shared_ptr<Entry> entry, const std::string& method) {
    entry->last_used_ns.store(SteadyNowNs());
    std::lock_guard<std::mutex> lock(mutex_);
    if (grpc::Status s = CheckRoomLocked(id, method); !s.ok()) return s;
    entries_.emplace(id, std::move(entry));
    LogEvent(service_, kind_ + "_opened", {{"session", id}});
    return grpc::Status::OK;
  }

  // The entry (marked as used now), or null for an unknown id.
  std::shared_ptr<Entry> Find(const std::string& id) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return nullptr;
    it->second->last_used_ns.store(SteadyNowNs());
    return it->second;
  }

  // Removes and returns the entry (null for an unknown id). A call in progress keeps its entry alive.
  std::shared_ptr<Entry> Remove(const std::string& id) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return nullptr;
    std::shared_ptr<Entry> entry = std::move(it->second);
    entries_.erase(it);
    LogEvent(service_, kind_ + "_closed", {{"session", id}});
    return entry;
  }

 private:
  grpc::Status CheckRoomLocked(const std::string& id, const std::string& method) const {
    if (entries_.count(id) > 0) {
      return grpc::Status(grpc::StatusCode::ALREADY_EXISTS, absl::StrCat(method, ": session exists"));
    }
    if (static_cast<int64_t>(entries_.size()) >= max_sessions_) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          absl::StrCat(service_, " holds its limit of ", max_sessions_, " sessions"));
    }
    return grpc::Status::OK;
  }

  void ReapIdle() {
    while (!stop_.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      std::vector<std::string> idle;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        const int64_t now = SteadyNowNs();
        for (auto it = entries_.begin(); it != entries_.end();) {
          if (now - it->second->last_used_ns.load() > idle_timeout_ns_) {
            idle.push_back(it->first);
            it = entries_.erase(it);  // a call in progress keeps its entry alive until it returns
          } else {
            ++it;
          }
        }
      }
      for (const std::string& id : idle)
        LogEvent(service_, kind_ + "_closed", {{"session", id}, {"reason", "idle timeout"}});
    }
  }

  const std::string service_, kind_;
  const int64_t max_sessions_;
  const int64_t idle_timeout_ns_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Entry>> entries_;
  std::atomic<bool> stop_{false};
  std::thread reaper_;  // last: starts once everything above is initialised
};

}  // namespace hislam::services
