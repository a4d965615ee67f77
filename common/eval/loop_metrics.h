// Ground-truth check of detected loop closures: a loop pair is true when the two cameras, at their
// ground-truth poses, can see the same surfaces: centres within max_distance_m and optical axes within
// max_angle_deg. The loop-closure issue asks that loops be found at the revisits and that no false loop be
// accepted; this is how `hislam_eval loops` counts both.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/io/trajectory.h"

namespace hislam {

struct LoopPair {
  int64_t query_timestamp_ns = 0;
  int64_t match_timestamp_ns = 0;
};

struct LoopMetricsOptions {
  double max_distance_m = 1.0;          // camera centres (room-scale views overlap within a metre)
  double max_angle_deg = 45.0;          // optical axes
  double max_time_difference_s = 0.01;  // association of a loop's timestamps with the reference's

  absl::Status Validate() const;
};

struct LoopPairEvaluation {
  LoopPair pair;
  double distance_m = 0.0;
  double angle_deg = 0.0;
  bool associated = false;  // both timestamps found in the reference
  bool is_true = false;
};

struct LoopMetrics {
  std::vector<LoopPairEvaluation> pairs;
  int64_t true_loops = 0;
  int64_t false_loops = 0;
  int64_t unassociated = 0;
};

absl::StatusOr<LoopMetrics> EvaluateLoops(const Trajectory& reference, const std::vector<LoopPair>& loops,
                                          const LoopMetricsOptions& options = {});

// The `loop` lines of hislam_run's loops.txt (`loop <query_id> <match_id> <query_time_s> <match_time_s>
// ...`); other lines are skipped. NotFound / InvalidArgument for a missing file or a malformed loop line.
absl::StatusOr<std::vector<LoopPair>> ReadLoopPairs(const std::string& path);

}  // namespace hislam
