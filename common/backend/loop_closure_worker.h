// Runs a LoopClosure in its own thread beside the frontend (paper Sec. III-B: "loop closure detection runs
// in parallel to the tracking process"). The frontend thread hands over snapshots and picks up finished
// outputs; it never waits for the backend, except in WaitIdle() (end of a sequence). One snapshot at a
// time: Submit() refuses while the worker is busy, and the caller simply submits a newer snapshot later
// (the backend searches every keyframe it has not seen yet, so nothing is lost by skipping one).
#pragma once

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/loop_closure.h"

namespace hislam {

class LoopClosureWorker {
 public:
  explicit LoopClosureWorker(std::unique_ptr<LoopClosure> closure);
  ~LoopClosureWorker();  // finishes the snapshot in progress, then stops
  LoopClosureWorker(const LoopClosureWorker&) = delete;
  LoopClosureWorker& operator=(const LoopClosureWorker&) = delete;

  bool busy() const;
  // Whether the next snapshot should carry the frontend's edges (a PGBA is due).
  bool wants_edges() const { return closure_->wants_edges(); }
  // Unavailable while a snapshot is in progress (nothing is queued then). final: LoopClosure::Process's.
  absl::Status Submit(FrontendSnapshot snapshot, bool final = false);
  // Outputs finished since the last call, in order.
  std::vector<absl::StatusOr<LoopClosureOutput>> TakeOutputs();
  // Blocks until the snapshot in progress (if any) is done.
  void WaitIdle();

 private:
  void Run();

  std::unique_ptr<LoopClosure> closure_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::optional<FrontendSnapshot> pending_;
  bool pending_final_ = false;
  bool working_ = false;
  bool stop_ = false;
  std::vector<absl::StatusOr<LoopClosureOutput>> outputs_;
  std::thread thread_;  // last: starts after the members above exist
};

}  // namespace hislam
