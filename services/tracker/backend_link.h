// Runs a tracker session's loop closure on the backend service, in the link's own thread beside tracking,
// as the in-process LoopClosureWorker does (and with the same timing rule, LoopClosureWorkerOptions): the
// snapshot of a keyframe goes to the backend, and its output is applied at the apply_after_keyframes-th
// keyframe after it, tracking waiting there only if the backend is not done - so a run through the services
// gives the trajectory that hislam_run gives. apply_after_keyframes < 0: snapshots are taken whenever the
// previous pass is done and outputs applied when they arrive (tracking never waits; not reproducible).
// Keyframe images go once (the backend reports which it holds).
#pragma once

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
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
              double deadline_seconds, int apply_after_keyframes, SnapshotFunction snapshot,
              ApplyFunction apply);
  ~BackendLink();  // cancels the call in flight

  // After a new keyframe, in the stream's thread without the session lock held: applies the output that is
  // due (waiting for it up to the deadline), then takes the next snapshot if none is outstanding.
  void OnKeyframe();
  // End of the sequence, in the caller's thread: waits for the pass in flight, then searches the newest
  // keyframes and runs the PGBA that made due (DROID-style final passes). Without the session lock held.
  absl::Status RunFinalPasses(double timeout_seconds);
  int64_t failures() const;

 private:
  void Run();
  // Sends a snapshot, records what the backend holds and wants; the output.
  absl::StatusOr<BackendOutput> Exchange(const BackendSnapshot& snapshot);
  // Snapshot, exchange and apply, in the calling thread.
  absl::Status Pass(bool final);
  void CountFailure(const absl::Status& status, const char* event);

  std::shared_ptr<v1::Backend::Stub> stub_;
  const std::string session_id_, token_;
  const double deadline_seconds_;
  const int apply_after_keyframes_;
  SnapshotFunction snapshot_;
  ApplyFunction apply_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  bool pending_ = false, working_ = false, stop_ = false;
  // apply_after_keyframes >= 0: the snapshot for the thread to send, its output, and whether one of them is
  // outstanding (taken but not applied) with the keyframes since.
  std::optional<BackendSnapshot> request_;
  std::optional<absl::StatusOr<BackendOutput>> result_;
  bool outstanding_ = false;
  int64_t keyframes_since_snapshot_ = 0;
  grpc::ClientContext* in_flight_ = nullptr;
  int64_t failures_ = 0;
  std::set<int64_t> known_;  // guarded by mutex_ (the final passes run in another thread)
  bool wants_edges_ = false;
  std::thread thread_;
};

}  // namespace hislam::services
