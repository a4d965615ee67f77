// Sim(3) pose-graph optimisation over relative-pose factors: the pose-graph part of HI-SLAM's loop-closure
// PGBA (Sec. III-B, Eq. 5-6). Keyframe poses become Sim(3) (scale 1 where they come from the tracker), each
// factor says what camera j looks like from camera i, and Levenberg-Marquardt finds the poses (and per-
// keyframe scales) that agree best with all factors. A loop factor that disagrees with the chained frontend
// factors pulls the drift out of the whole chain, scale included: monocular drift is a Sim(3) drift.
//
// Residual of factor (i, j) with measurement Z_ij (camera i from camera j):
//     r_ij = Log(Z_ij^-1 * T_i^-1 * T_j)            (T = world_from_camera, tangent [v; omega; sigma])
// cost = 1/2 sum r^T Lambda r with the factor's information Lambda (Eq. 5's inverse covariance). Updates are
// left-multiplied, T <- Exp(delta) T; to first order r(delta) = r + J (delta_j - delta_i) with
//     J = Jl^-1(r) Ad(Z_ij^-1 T_i^-1),
// Jl the Sim(3) left Jacobian. Fixed nodes (at least one: a Sim(3) graph has a 7-DoF gauge) are not moved.
// The normal equations are sparse (7x7 blocks per factor) and solved by sparse Cholesky (Eigen).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry/sim3.h"

namespace hislam {

struct RelativeSim3Factor {
  int64_t i = 0;  // node indices into the pose vector
  int64_t j = 0;
  Sim3d measured_i_from_j;  // Z_ij
  // Information (inverse covariance) of r_ij, symmetric positive semi-definite, tangent order
  // [v; omega; sigma]. Identity = unit weights.
  Eigen::Matrix<double, 7, 7> information = Eigen::Matrix<double, 7, 7>::Identity();
};

struct Sim3PoseGraphOptions {
  int max_iterations = 50;  // Levenberg-Marquardt iterations; >= 1
  // Initial damping lambda (added as lambda * diag(H), Marquardt's scaling); multiplied by 10 after a
  // rejected step and by 0.1 after an accepted one. > 0.
  double initial_lambda = 1e-6;
  // Stop when an accepted step lowers the cost by less than this fraction of it, or when the step's largest
  // tangent component is below step_tolerance. >= 0 each.
  double function_tolerance = 1e-12;
  double step_tolerance = 1e-12;

  absl::Status Validate() const;
};

struct Sim3PoseGraphSummary {
  double initial_cost = 0.0;  // 1/2 sum r^T Lambda r before / after
  double final_cost = 0.0;
  int iterations = 0;  // accepted and rejected steps
  bool converged = false;
  double seconds = 0.0;
};

// Optimises world_from_node in place. fixed_nodes: indices that stay (non-empty, in range). InvalidArgument
// for factors that name unknown nodes, a node paired with itself, non-finite measurements or information,
// or an empty fixed set; poses are left unchanged then. Steps that do not lower the cost are rejected, so the
// result is never worse than the input.
absl::StatusOr<Sim3PoseGraphSummary> OptimizeSim3PoseGraph(const std::vector<RelativeSim3Factor>& factors,
                                                           const std::vector<int64_t>& fixed_nodes,
                                                           const Sim3PoseGraphOptions& options,
                                                           std::vector<Sim3d>* world_from_node);

// 1/2 sum r^T Lambda r of the factors at these poses (nodes assumed valid).
double Sim3PoseGraphCost(const std::vector<RelativeSim3Factor>& factors,
                         const std::vector<Sim3d>& world_from_node);

}  // namespace hislam
