#include "common/eval/trajectory_metrics.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/geometry/umeyama.h"
#include "common/io/trajectory_io.h"

namespace hislam {

absl::StatusOr<TrajectoryAlignment> ParseTrajectoryAlignment(absl::string_view text) {
  if (text == "none") return TrajectoryAlignment::kNone;
  if (text == "se3") return TrajectoryAlignment::kSe3;
  if (text == "sim3") return TrajectoryAlignment::kSim3;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown trajectory alignment '", text, "' (expected sim3, se3 or none)"));
}

const char* TrajectoryAlignmentName(TrajectoryAlignment alignment) {
  switch (alignment) {
    case TrajectoryAlignment::kNone:
      return "none";
    case TrajectoryAlignment::kSe3:
      return "se3";
    case TrajectoryAlignment::kSim3:
      return "sim3";
  }
  return "unknown";
}

absl::Status TrajectoryEvaluationOptions::Validate() const {
  RETURN_IF_ERROR(association.Validate());
  if (rpe_delta_frames < 1) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "TrajectoryEvaluationOptions.rpe_delta_frames must be >= 1, got %d", rpe_delta_frames));
  }
  return absl::OkStatus();
}

absl::StatusOr<TrajectoryEvaluation> EvaluateTrajectory(const Trajectory& reference,
                                                        const Trajectory& estimate,
                                                        const TrajectoryEvaluationOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  TrajectoryEvaluation result;
  result.reference_poses = static_cast<int64_t>(reference.size());
  result.estimate_poses = static_cast<int64_t>(estimate.size());
  ASSIGN_OR_RETURN(result.association, AssociateTrajectories(reference, estimate, options.association));

  const size_t n = result.association.size();
  std::vector<Se3d> ref_poses(n), est_poses(n);
  std::vector<Eigen::Vector3d> ref_positions(n), est_positions(n);
  for (size_t k = 0; k < n; ++k) {
    ref_poses[k] = reference[result.association.reference_indices[k]].world_from_camera;
    est_poses[k] = estimate[result.association.estimate_indices[k]].world_from_camera;
    ref_positions[k] = ref_poses[k].translation();
    est_positions[k] = est_poses[k].translation();
  }

  if (options.alignment != TrajectoryAlignment::kNone) {
    const bool with_scale = options.alignment == TrajectoryAlignment::kSim3;
    absl::StatusOr<Sim3d> alignment = UmeyamaAlignment(est_positions, ref_positions, with_scale);
    if (!alignment.ok()) {
      return absl::Status(alignment.status().code(),
                          absl::StrCat("trajectory alignment (", TrajectoryAlignmentName(options.alignment),
                                       ", ", n, " matched poses) failed: ", alignment.status().message()));
    }
    result.reference_from_estimate = *alignment;
  }
  const Sim3d& align = result.reference_from_estimate;
  // evo: traj.scale(s) then traj.transform(se3(R, t)); rotations are premultiplied, positions mapped by
  // Sim(3).
  for (size_t k = 0; k < n; ++k) {
    est_poses[k] = Se3d(align.rotation() * est_poses[k].rotation(), align * est_positions[k]);
  }

  result.ate_errors_m.resize(n);
  for (size_t k = 0; k < n; ++k) {
    result.ate_errors_m[k] = (ref_poses[k].translation() - est_poses[k].translation()).norm();
    // Inputs are finite (the readers check), so a non-finite error means a numerical failure; report it
    // instead of computing statistics (sorting NaNs for the median is undefined behaviour).
    if (!std::isfinite(result.ate_errors_m[k])) {
      return absl::InternalError(absl::StrCat("trajectory error of matched pose ", k,
                                              " is not finite after alignment"));
    }
  }
  result.ate_m = ComputeErrorStatistics(result.ate_errors_m);

  const size_t delta = static_cast<size_t>(options.rpe_delta_frames);
  for (size_t i = 0; i + delta < n; i += delta) {
    const Se3d ref_relative = ref_poses[i].Inverse() * ref_poses[i + delta];
    const Se3d est_relative = est_poses[i].Inverse() * est_poses[i + delta];
    const Se3d error = ref_relative.Inverse() * est_relative;
    result.rpe_errors_m.push_back(error.translation().norm());
  }
  result.rpe_translation_m = ComputeErrorStatistics(result.rpe_errors_m);
  return result;
}

absl::StatusOr<std::vector<TrajectorySegment>> EvaluateTrajectorySegments(
    const Trajectory& reference, const Trajectory& estimate, int64_t segment_poses,
    const TrajectoryEvaluationOptions& options) {
  if (segment_poses < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("EvaluateTrajectorySegments: segment_poses must be >= 3, got ", segment_poses));
  }
  // One association over the whole trajectories (as EvaluateTrajectory makes it), then the matched pairs
  // split by reference index: associating each piece alone would iterate the other side when the estimate is
  // the denser one and could count an estimate pose twice.
  ASSIGN_OR_RETURN(const TimeAssociation association,
                   AssociateTrajectories(reference, estimate, options.association));
  TrajectoryEvaluationOptions piece_options = options;
  piece_options.association.time_offset_s = 0.0;  // the pieces below carry the reference's stamps
  const int64_t n = static_cast<int64_t>(reference.size());
  std::vector<TrajectorySegment> segments;
  for (int64_t first = 0; first < n; first += segment_poses) {
    int64_t last = std::min(first + segment_poses, n) - 1;
    if (n - 1 - last < 3) last = n - 1;  // a short remainder joins this piece
    TrajectorySegment segment{first, last, /*evaluated=*/false, TrajectoryEvaluation()};
    Trajectory piece_reference, piece_estimate;
    TimeAssociation pairs;  // indices into the whole trajectories
    for (size_t k = 0; k < association.size(); ++k) {
      const int64_t r = association.reference_indices[k], e = association.estimate_indices[k];
      if (r < first || r > last) continue;
      piece_reference.push_back(reference[r]);
      piece_estimate.push_back({reference[r].timestamp_ns, estimate[e].world_from_camera});
      pairs.reference_indices.push_back(r);
      pairs.estimate_indices.push_back(e);
    }
    if (piece_reference.size() >= 3) {
      absl::StatusOr<TrajectoryEvaluation> evaluation =
          EvaluateTrajectory(piece_reference, piece_estimate, piece_options);
      if (!evaluation.ok()) {
        return absl::Status(evaluation.status().code(), absl::StrCat("reference poses ", first, "-", last,
                                                                     ": ", evaluation.status().message()));
      }
      segment.evaluation = *std::move(evaluation);
      segment.evaluated = true;
    }
    segment.evaluation.association = std::move(pairs);
    segments.push_back(std::move(segment));
    if (last == n - 1) break;
  }
  return segments;
}

ErrorStatistics PooledAte(const std::vector<TrajectorySegment>& segments) {
  std::vector<double> errors;
  for (const TrajectorySegment& segment : segments) {
    if (!segment.evaluated) continue;
    errors.insert(errors.end(), segment.evaluation.ate_errors_m.begin(),
                  segment.evaluation.ate_errors_m.end());
  }
  return ComputeErrorStatistics(errors);
}

absl::StatusOr<TrajectoryEvaluation> EvaluateTumFiles(const std::string& reference_path,
                                                      const std::string& estimate_path,
                                                      const TrajectoryEvaluationOptions& options) {
  ASSIGN_OR_RETURN(const Trajectory reference, ReadTumTrajectory(reference_path));
  ASSIGN_OR_RETURN(const Trajectory estimate, ReadTumTrajectory(estimate_path));
  if (reference.empty()) return absl::InvalidArgumentError(absl::StrCat(reference_path, ": no poses"));
  if (estimate.empty()) return absl::InvalidArgumentError(absl::StrCat(estimate_path, ": no poses"));
  return EvaluateTrajectory(reference, estimate, options);
}

}  // namespace hislam
