// The loop-closure backend (paper Sec. III-B) on snapshots of the frontend: for every keyframe it has not
// searched yet, loop candidates by the paper's three criteria (loop_detection.h), verified with the matcher
// (loop_verification.h); accepted pairs become loop edges in both directions, kept by keyframe id with their
// targets and weights (the set E* of Eq. 6; they stay here rather than in the frontend's graph, where they
// would also turn into relative-pose factors and count twice). When enough new loops have been accepted, the
// Sim(3) PGBA (pgba.h) runs over all keyframes with every loop edge and a relative-pose factor per frontend
// edge of the snapshot, and the result is handed out as one correction per keyframe,
// D = T_new T_old^-1, for Frontend::ApplyWorldCorrections().
//
// Snapshots without edges (they are the large part) are enough for the search; when a PGBA is due and the
// snapshot has no edges, it waits for the next snapshot and wants_edges() says so.
//
// Not thread-safe; LoopClosureWorker runs it in its own thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/loop_detection.h"
#include "common/backend/loop_verification.h"
#include "common/backend/pgba.h"
#include "common/tracking/dense_matcher.h"
#include "common/tracking/frontend.h"

namespace hislam {

struct LoopClosureOptions {
  LoopDetectionOptions detection;
  LoopVerificationOptions verification;
  PgbaOptions pgba;
  // A PGBA runs once at least this many loop pairs were accepted since the last one ("upon a few loop
  // closure candidates", Sec. III-B). Default 1: correct as soon as a loop is known. >= 1.
  int64_t min_new_loops = 1;
  // The newest keyframes are not searched yet: the frontend may still drop them as redundant (it considers
  // the second newest after every new keyframe), and a loop edge of a dropped keyframe is lost. Default 2.
  // Measured on a generated two-lap room (320x240): 3 of the first 4 accepted pairs named keyframes that
  // were dropped right after. >= 0.
  int64_t unsettled_keyframes = 2;

  absl::Status Validate() const;
};

struct LoopEvent {  // one accepted pair (both directions became loop edges)
  int64_t query_id = 0, match_id = 0;
  int64_t query_timestamp_ns = 0, match_timestamp_ns = 0;
  double flow_distance = 0.0, rotation_deg = 0.0;
  double forward_mean_weight = 0.0, backward_mean_weight = 0.0;
};

struct PgbaEvent {
  int64_t num_keyframes = 0;
  int64_t num_loop_edges = 0, num_factors = 0, num_failed_factors = 0;
  double reprojection_cost_before = 0.0, reprojection_cost_after = 0.0;
  double factor_cost_before = 0.0, factor_cost_after = 0.0;
  int iterations = 0;
  double seconds = 0.0, factor_seconds = 0.0;
  double max_scale_correction = 0.0;  // max |log s| over the keyframes' corrections
  int64_t snapshot_correction_version = 0;
};

struct LoopClosureOutput {
  int64_t queries = 0;     // keyframes searched in this call
  int64_t candidates = 0;  // candidates verified
  std::vector<LoopEvent> accepted;
  std::optional<PgbaEvent> pgba;
  // The correction (empty unless a PGBA ran): ids increasing, with D = T_new T_old^-1 each.
  std::vector<int64_t> correction_ids;
  std::vector<Sim3d> corrections;
};

class LoopClosure {
 public:
  // matcher: used to verify candidates (the same kind and options as the frontend's: it reads the frontend's
  // cached features). InvalidArgument for bad options or a null matcher.
  static absl::StatusOr<std::unique_ptr<LoopClosure>> Create(const LoopClosureOptions& options,
                                                             std::unique_ptr<DenseMatcher> matcher);

  // Searches the snapshot's keyframes newer than the last searched one, except the newest
  // LoopClosureOptions::unsettled_keyframes unless `final`, and, when due and the snapshot has edges, runs
  // the PGBA. Errors of the parts are passed on; the loops found so far are kept.
  absl::StatusOr<LoopClosureOutput> Process(const FrontendSnapshot& snapshot, bool final = false);

  bool wants_edges() const { return pgba_due_.load(); }
  int64_t num_loop_pairs() const { return static_cast<int64_t>(loops_.size()); }
  const LoopClosureOptions& options() const { return options_; }

 private:
  struct StoredLoop {
    LoopEvent event;
    // Edge query -> match and match -> query.
    torch::Tensor forward_targets, forward_weights, backward_targets, backward_weights;
  };
  LoopClosure(const LoopClosureOptions& options, std::unique_ptr<DenseMatcher> matcher)
      : options_(options), matcher_(std::move(matcher)) {}
  absl::Status Search(const FrontendSnapshot& snapshot, bool final, LoopClosureOutput* output);
  absl::Status Correct(const FrontendSnapshot& snapshot, LoopClosureOutput* output);

  LoopClosureOptions options_;
  std::unique_ptr<DenseMatcher> matcher_;
  std::vector<StoredLoop> loops_;
  int64_t last_searched_id_ = -1;
  int64_t new_loops_ = 0;
  std::atomic<bool> pgba_due_{false};
};

}  // namespace hislam
