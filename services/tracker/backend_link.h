// Runs a tracker session's loop closure on the backend service: after a new keyframe (KeyframeAdded) its
// thread takes a snapshot when the previous one is done, has the backend process it and applies the output
// (loops, and after a PGBA the global update) - the frontend never waits for the backend, as with the
// in-process LoopClosureWorker. Keyframe images go once (the backend reports which it holds).
#pragma once

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "common/pipeline/backend_session.h"
#include "hislam/v1/backend_service.grpc.pb.h"

namespace hislam::services {

class BackendLink {
 public:
  // Called from the link's thread; they lock the session themselves.
  using SnapshotFunction = std::function<absl::StatusOr<BackendSnapshot>(bool with_edges, bool final,
                                                                         const std::set<int64_t>& known)>;
  using ApplyFunction = std::function<absl::Status(const BackendOutput& output)>;

  BackendLink(std::shared_ptr<v1::Backend::Stub> stub, std::string session_id, std::string token,
              double deadline_seconds, SnapshotFunction snapshot, ApplyFunction apply);
  ~BackendLink();  // cancels the call in flight

  void KeyframeAdded();
  // End of the sequence, in the caller's thread: waits for the pass in flight, then searches the newest
  // keyframes and runs the PGBA that made due (DROID-style final passes). Without the session lock held.
  absl::Status RunFinalPasses(double timeout_seconds);
  int64_t failures() const;

 private:
  void Run();
  absl::Status Pass(bool final);

  std::shared_ptr<v1::Backend::Stub> stub_;
  const std::string session_id_, token_;
  const double deadline_seconds_;
  SnapshotFunction snapshot_;
  ApplyFunction apply_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  bool pending_ = false, working_ = false, stop_ = false;
  grpc::ClientContext* in_flight_ = nullptr;
  int64_t failures_ = 0;
  std::set<int64_t> known_;  // guarded by mutex_ (the final passes run in another thread)
  bool wants_edges_ = false;
  std::thread thread_;
};

}  // namespace hislam::services
