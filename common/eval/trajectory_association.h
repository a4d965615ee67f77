// Timestamp association of a reference and an estimated trajectory, reproducing evo's
// `sync.associate_trajectories` (used by evo_ape / evo_rpe) exactly:
//   - The trajectory with fewer poses is iterated; when both have the same number of poses the estimate is
//     iterated (evo treats its first argument, the reference, as the longer one unless the second is strictly
//     longer).
//   - Each pose of the iterated trajectory is matched to the pose of the other trajectory with the smallest
//     |t_other - t_iterated| (the first such pose on ties, like numpy.argmin) and kept when that difference
//     is <= max_time_difference_s. A pose of the longer trajectory may be matched more than once.
//   - The optional offset is added to the estimate's timestamps (evo --t_offset). evo adds it to the longer
//     trajectory's stamps (or subtracts it when the reference is the longer one); that arithmetic is kept.
//   - Timestamps are compared as double seconds, each the correctly rounded value of its decimal text, i.e.
//     the number Python's float() gives for the TUM file's timestamp field.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/io/trajectory.h"

namespace hislam {

struct AssociationOptions {
  // Largest accepted |t_ref - t_est| in seconds (evo's --t_max_diff, default 0.01 s). Must be >= 0.
  double max_time_difference_s = 0.01;
  // Seconds added to the estimate's timestamps before matching (evo's --t_offset). Must be finite.
  double time_offset_s = 0.0;

  absl::Status Validate() const;
};

// Matched pairs in evo's order (ascending index of the iterated, shorter trajectory):
// reference[reference_indices[k]] is paired with estimate[estimate_indices[k]].
struct TimeAssociation {
  std::vector<int64_t> reference_indices;
  std::vector<int64_t> estimate_indices;
  bool estimate_iterated = true;  // which side was iterated (the other may repeat indices)
  size_t size() const { return reference_indices.size(); }
};

// Nanoseconds to seconds, rounded exactly as parsing the decimal "seconds.nanoseconds" text would round.
double NanosecondsToSeconds(int64_t timestamp_ns);

// Core matcher on plain double stamps (evo's `matching_time_indices`): for every element of `iterated`, the
// argmin index into `searched`, kept when the absolute difference is <= max_diff. Uses binary search when
// `searched` is sorted (non-decreasing) and an exhaustive scan otherwise; both give numpy's answer.
void MatchTimeIndices(const std::vector<double>& iterated, const std::vector<double>& searched,
                      double max_diff, std::vector<int64_t>* iterated_indices,
                      std::vector<int64_t>* searched_indices);

// Errors: empty trajectory, invalid options, or no pair within max_time_difference_s.
absl::StatusOr<TimeAssociation> AssociateTrajectories(const Trajectory& reference, const Trajectory& estimate,
                                                      const AssociationOptions& options = {});

}  // namespace hislam
