// Sim(3) pose-graph bundle adjustment, PGBA (paper Sec. III-B, Eq. 6): the keyframe poses, converted to
// Sim(3) with scale 1, minimise
//   sum over loop edges (i, j) in E*   of the dense reprojection error of Eq. (1) with T_ij a Sim(3)
//   transform
// + sum over frontend edges (i, j) in E+ of the relative-pose factor of Eq. (5) (relative_pose_factor.h),
// and come back as a rigid pose plus a depth scale per keyframe (global_update.h).
//
// Reprojection with Sim(3) poses. A keyframe i with world_from_camera (s R, t) and inverse depth d sees the
// world point s R x(p)/d + t = R x(p)/(d/s) + t: the rigid pose (R, t) with the inverse depth d/s. Projection
// into camera j does not depend on j's scale. So the loop term is the frontend's SE(3) reprojection
// (dense_ba.h) at the rigid parts of the poses with the source depths divided by the source scale; its
// Jacobian for the left Sim(3) perturbation [v; omega; sigma] of world_from_camera follows by the chain rule
// (see pgba.cc).
//
// The depths of the loop edges stay fixed (Eq. 6 also lists them as unknowns). Why: a source depth map
// seen by a single loop edge can absorb the relative scale of the two keyframes (two views with free depths
// have a scale ambiguity), so freeing it would remove exactly the information that corrects the scale
// drift; the scale comes out of the source depths of both directions of each loop instead.
//
// Weighting of the two sums. The relative-pose factors' information is N / rho (Eq. 5: N = J^T Sigma J,
// rho the weighted residual sum after the fit), while a dense term weighs with Sigma itself. Both come from
// the same kind of data, so by default every loop edge's weights are divided by its own rho (from a
// relative-pose fit of the edge): a loop edge then counts as much as a frontend edge of the same quality,
// whatever DenseBaOptions::weight_scale is.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/backend/relative_pose_factor.h"
#include "common/backend/sim3_pose_graph.h"
#include "common/tracking/dense_ba.h"

namespace hislam {

struct PgbaOptions {
  // Reprojection of the loop edges: the frontend BA's weight scale and validity checks, and a robust loss
  // (the robust cost itself is what the optimiser compares). Huber at 2 px (1/8 resolution) instead of the
  // frontend's Cauchy at 0.2: at the start the loop edges' residuals ARE the drift (a 5 cm drift at 2 m is
  // 1.6 px at 1/8 of 512 px), and Cauchy at 0.2 px would weigh them down to 1/65 before they could pull;
  // Huber keeps them quadratic in that range and bounds gross mismatches.
  DenseBaOptions reprojection = [] {
    DenseBaOptions o;
    o.robust_loss = DenseBaOptions::RobustLoss::kHuber;
    o.robust_loss_scale = 2.0;
    return o;
  }();
  // The fits behind the relative-pose factors (and the loop edges' normalisation).
  RelativePoseFactorOptions relative_pose;
  // Levenberg-Marquardt over the Sim(3) poses. 20 iterations: the problem starts from the drifted poses but
  // is nearly quadratic once the loop edges' robust weights have settled.
  Sim3PoseGraphOptions solver = [] {
    Sim3PoseGraphOptions o;
    o.max_iterations = 20;
    return o;
  }();
  // Divide each loop edge's weights by its relative-pose fit's weighted residual (see the file comment).
  // Default true.
  bool normalize_loop_weights = true;

  absl::Status Validate() const;
};

// Edges between keyframes (indices into the problem's keyframes) with their dense measurements.
struct PgbaEdges {
  std::vector<int64_t> ii, jj;
  torch::Tensor targets;  // [E, h, w, 2] in j's 1/8 grid
  torch::Tensor weights;  // [E, h, w, 2] confidences

  int64_t size() const { return static_cast<int64_t>(ii.size()); }
};

struct PgbaProblem {
  torch::Tensor camera_from_world;         // [N, 7] current rigid estimates
  torch::Tensor inverse_depths;            // [N, h, w] (the 1/8 grid)
  torch::Tensor intrinsics;                // [4] of the 1/8 grid
  PgbaEdges loop_edges;                    // E*: dense reprojection terms
  PgbaEdges factor_edges;                  // E+: each becomes a relative-pose factor
  std::vector<int64_t> fixed_nodes = {0};  // gauge (7 DoF)
};

struct PgbaResult {
  std::vector<Sim3d> world_from_camera;  // [N] optimised; scale = depth scale of the keyframe
  int64_t num_factors = 0;               // relative-pose factors used
  int64_t num_failed_factors = 0;        // frontend edges without a factor (too few residuals)
  int64_t num_loop_edges = 0;            // loop edges used (an edge whose fit failed is left out)
  // Costs of the two sums before and after (the loop term's robust cost).
  double reprojection_cost_before = 0.0, reprojection_cost_after = 0.0;
  double factor_cost_before = 0.0, factor_cost_after = 0.0;
  Sim3PoseGraphSummary solver;
  double factor_seconds = 0.0;  // estimating the relative-pose factors
  double seconds = 0.0;         // everything
};

// InvalidArgument for bad shapes, indices or options; FailedPrecondition when no loop edge survives its fit.
// The inputs are not modified.
absl::StatusOr<PgbaResult> RunPgba(const PgbaProblem& problem, const PgbaOptions& options = {});

}  // namespace hislam
