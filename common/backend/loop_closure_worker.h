// Runs a LoopClosure in its own thread beside the frontend (paper Sec. III-B: "loop closure detection runs
// in parallel to the tracking process"). The frontend thread hands over snapshots and picks up finished
// outputs. One snapshot at a time: Submit() refuses while the worker is busy (a snapshot submitted whose
// output was not taken yet), and the caller simply submits a newer snapshot later (the backend searches
// every keyframe it has not seen yet, so nothing is lost by skipping one).
//
// When an output is applied decides the result: a PGBA correction landing one keyframe earlier or later
// changes what the following local and final BAs converge to. Applied whenever it happens to be done
// (apply_after_keyframes < 0), a run depends on the machine's load: on a generated two-lap room the same
// five PGBAs gave 7 mm ATE in three runs and 210 mm in a fourth that shared two cores with three others.
// So the output of a snapshot taken at a keyframe is applied at the apply_after_keyframes-th keyframe after
// it (OnKeyframe, by default the next one), and the frontend waits there only if the backend is not done.
#pragma once

#include <c10/core/Event.h>
#include <c10/core/Stream.h>

#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/loop_closure.h"

namespace hislam {

struct LoopClosureWorkerOptions {
  // Keyframes between a snapshot and the application of its output (the frontend waits at that keyframe if
  // the backend is still busy). < 0: outputs are taken whenever they are done (TakeOutputs, never waits;
  // not reproducible). Default 1, the earliest fixed point: the later a correction lands, the more new
  // keyframes only inherit the newest keyframe's correction. Measured on generated two-lap rooms (CPU, every
  // 3rd frame): seed 5 full ATE 6.9 mm with 1 against 16.8 mm with 3 (keyframes 4.7 / 4.8 mm); tracking
  // never waited on the CPU (a search and PGBA of ~100 keyframes take 0.4-2 s, a keyframe comes every ~4 s).
  // Faster tracking (CUDA at the camera's rate) may need more keyframes of slack.
  int apply_after_keyframes = 1;
  // The device stream the worker thread queues its work on (a thread's current stream is its own, so the
  // worker does not inherit the frontend's). Unset: the thread's default. The tracker session passes its
  // frontend's stream or, by default, a stream of the worker's own
  // (TrackerSessionOptions::own_loop_closure_cuda_stream). When it is another stream than the
  // one current on the submitting thread, Submit records an event there that this stream waits for before
  // the snapshot is read, and the worker marks the snapshot's device tensors as used on this stream
  // (record_stream), so that the frontend's allocator does not hand their memory out again while the
  // worker's kernels may still read it. The outputs are host values, so nothing flows back on the device.
  std::optional<c10::Stream> stream;
};

class LoopClosureWorker {
 public:
  explicit LoopClosureWorker(std::unique_ptr<LoopClosure> closure,
                             const LoopClosureWorkerOptions& options = LoopClosureWorkerOptions());
  ~LoopClosureWorker();  // finishes the snapshot in progress, then stops
  LoopClosureWorker(const LoopClosureWorker&) = delete;
  LoopClosureWorker& operator=(const LoopClosureWorker&) = delete;

  // A snapshot was submitted and its output not taken yet.
  bool busy() const;
  // Whether the next snapshot should carry the frontend's edges (a PGBA is due).
  bool wants_edges() const { return closure_->wants_edges(); }
  // Unavailable while a snapshot is in progress (nothing is queued then). final: LoopClosure::Process's.
  absl::Status Submit(FrontendSnapshot snapshot, bool final = false);
  // Outputs finished since the last call, in order (whenever they are done: for apply_after_keyframes < 0
  // and the end of a sequence).
  std::vector<absl::StatusOr<LoopClosureOutput>> TakeOutputs();
  // Called by the frontend thread after each new keyframe, before a Submit: the output that is due now
  // (waiting for it if needed), or nothing. With apply_after_keyframes < 0, whatever is done.
  std::vector<absl::StatusOr<LoopClosureOutput>> OnKeyframe();
  // Called by the frontend thread after every frame: whatever is done with apply_after_keyframes < 0 (outputs
  // apply as they come), else nothing (they wait for their keyframe, OnKeyframe).
  std::vector<absl::StatusOr<LoopClosureOutput>> OnFrame();
  // Total time OnKeyframe waited for the backend.
  double waited_seconds() const;
  // Blocks until the snapshot in progress (if any) is done.
  void WaitIdle();

 private:
  void Run();

  std::unique_ptr<LoopClosure> closure_;
  const LoopClosureWorkerOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::optional<FrontendSnapshot> pending_;
  // Recorded by Submit on the submitting thread's stream when options_.stream is another one.
  std::optional<c10::Event> pending_ready_;
  bool pending_final_ = false;
  bool working_ = false;
  bool stop_ = false;
  bool outstanding_ = false;            // submitted, output not taken yet
  int64_t keyframes_since_submit_ = 0;  // OnKeyframe calls while outstanding_
  double waited_seconds_ = 0.0;
  std::vector<absl::StatusOr<LoopClosureOutput>> outputs_;
  std::thread thread_;  // last: starts after the members above exist
};

// How the frontend's owner applies one output (counting, logging, correcting the frontend and the map).
using LoopOutputHandler = std::function<absl::Status(const absl::StatusOr<LoopClosureOutput>&)>;

// After a new keyframe of `frontend`: hands the output that is due to `handle`, then submits a snapshot
// (with the edges when a PGBA is due) if the worker is free and the frontend is past its warm-up.
absl::Status LoopClosureAfterKeyframe(const Frontend& frontend, LoopClosureWorker* worker,
                                      const LoopOutputHandler& handle);
// End of the sequence: the snapshot in progress and its output, then the final passes (DROID-style: search
// the newest keyframes too, then the PGBA that this made due), each output to `handle`.
absl::Status FinishLoopClosure(const Frontend& frontend, LoopClosureWorker* worker,
                               const LoopOutputHandler& handle);

}  // namespace hislam
