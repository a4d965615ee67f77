// Absolute and relative trajectory error as evo computes them for `evo_ape tum REF EST -as` and
// `evo_rpe tum REF EST -as` (translation part, delta 1 frame), the protocol of the HI-SLAM / DROID-SLAM
// papers.
//
// Procedure (EvaluateTrajectory):
//   1. Associate by timestamp (trajectory_association.h; evo's sync.associate_trajectories).
//   2. Align the matched estimate positions to the matched reference positions with Umeyama's method
//      (evo's trajectory.align): Sim(3) (like -as), SE(3) (like -a) or no alignment. The estimate poses
//      become P_k = (R_a R_k, s R_a t_k + t_a): positions are scaled, then the rigid transform is applied on
//      the left.
//   3. APE translation part: e_k = || t(Q_k) - t(P_k) || per matched pair (Q = reference).
//   4. RPE translation part (evo_rpe, delta d frames, consecutive pairs i = 0, d, 2d, ... in matched order):
//      E_i = (Q_i^-1 Q_{i+d})^-1 (P_i^-1 P_{i+d}), error = || t(E_i) || on the aligned estimate. The rigid
//      part of the alignment cancels in P_i^-1 P_{i+d}; its scale does not.
// Statistics follow numpy: rmse, mean, median, population std, min, max, sse.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/eval/error_statistics.h"
#include "common/eval/trajectory_association.h"
#include "common/geometry/sim3.h"
#include "common/io/trajectory.h"

namespace hislam {

enum class TrajectoryAlignment {
  kNone,  // compare as given
  kSe3,   // rigid Umeyama alignment (evo -a)
  kSim3,  // similarity Umeyama alignment (evo -as), the monocular SLAM protocol
};

// "none", "se3", "sim3" (case-sensitive).
absl::StatusOr<TrajectoryAlignment> ParseTrajectoryAlignment(absl::string_view text);
const char* TrajectoryAlignmentName(TrajectoryAlignment alignment);

struct TrajectoryEvaluationOptions {
  AssociationOptions association;                              // evo defaults: 0.01 s, no offset
  TrajectoryAlignment alignment = TrajectoryAlignment::kSim3;  // default: evo -as
  int rpe_delta_frames = 1;  // evo_rpe --delta 1 --delta_unit f; must be >= 1

  absl::Status Validate() const;
};

struct TrajectoryEvaluation {
  int64_t reference_poses = 0;
  int64_t estimate_poses = 0;
  TimeAssociation association;
  // The transform applied to the estimate (identity for kNone, unit scale for kSe3).
  Sim3d reference_from_estimate;
  std::vector<double> ate_errors_m;   // one per matched pair, in association order
  ErrorStatistics ate_m;              // APE translation part, metres
  std::vector<double> rpe_errors_m;   // one per consecutive pair; empty when fewer than delta + 1 matches
  ErrorStatistics rpe_translation_m;  // RPE translation part, metres (count 0 when there are no pairs)

  int64_t matched() const { return static_cast<int64_t>(association.size()); }
  double scale() const { return reference_from_estimate.scale(); }
};

// Errors: association failures (no poses, no match), invalid options, degenerate alignment (from
// UmeyamaAlignment, e.g. fewer than 3 matched poses or collinear positions for SE(3)/Sim(3)).
absl::StatusOr<TrajectoryEvaluation> EvaluateTrajectory(const Trajectory& reference,
                                                        const Trajectory& estimate,
                                                        const TrajectoryEvaluationOptions& options = {});

// One piece of a segmented evaluation: reference poses [first, last] (indices into the reference) and the
// evaluation of the estimate against them alone (its own alignment).
struct TrajectorySegment {
  int64_t first_reference = 0;
  int64_t last_reference = 0;
  // False when fewer than 3 estimate poses fall in the piece (e.g. keyframes only): no alignment, left out
  // of PooledAte.
  bool evaluated = false;
  TrajectoryEvaluation evaluation;
};

// The reference cut into consecutive pieces of `segment_poses` poses (a last piece of fewer than 3 joins the
// one before), each evaluated with its own alignment on the pairs of one association of the whole
// trajectories that fall in it (TrajectorySegment::evaluation.association indexes the whole trajectories).
// Why: a reference assembled from separately registered fragments has seams that no single rigid alignment
// follows. Open3D's reconstruction system
// (the Augmented ICL-NUIM pseudo-ground truth in ../shared/data) registers fragments of 100 frames; its
// livingroom1 trajectory steps 4.3 cm between frames 99 and 100 where its neighbours step 2.0 cm.
// Errors as EvaluateTrajectory for any piece, and InvalidArgument for segment_poses < 3.
absl::StatusOr<std::vector<TrajectorySegment>> EvaluateTrajectorySegments(
    const Trajectory& reference, const Trajectory& estimate, int64_t segment_poses,
    const TrajectoryEvaluationOptions& options = {});

// The ATE statistics of all evaluated segments' errors together.
ErrorStatistics PooledAte(const std::vector<TrajectorySegment>& segments);

// Reads both TUM files (errors name path:line) and evaluates them.
absl::StatusOr<TrajectoryEvaluation> EvaluateTumFiles(const std::string& reference_path,
                                                      const std::string& estimate_path,
                                                      const TrajectoryEvaluationOptions& options = {});

}  // namespace hislam
