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
#include <map>
#include <utility>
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

// Gauss-Newton normal equations of a cost over the nodes, cost(Exp(delta) T) ~ cost + g^T delta +
// 1/2 delta^T H delta (delta stacked per node, [v; omega; sigma] each): H as 7x7 blocks keyed by (row node,
// column node), both orders stored; g per node.
struct Sim3NormalEquations {
  std::map<std::pair<int64_t, int64_t>, Eigen::Matrix<double, 7, 7>> hessian;
  std::vector<Eigen::Matrix<double, 7, 1>> gradient;  // one per node

  explicit Sim3NormalEquations(int64_t num_nodes)
      : gradient(num_nodes, Eigen::Matrix<double, 7, 1>::Zero()) {}
  // H_ab += block (and H_ba += block^T when a != b).
  void AddBlock(int64_t a, int64_t b, const Eigen::Matrix<double, 7, 7>& block);
};

// A further term of the objective over the same nodes, minimised together with the factors: the PGBA's dense
// reprojection terms of loop edges (pgba.h) are one. Both calls see the candidate poses of the optimiser.
class Sim3GraphTerm {
 public:
  virtual ~Sim3GraphTerm() = default;
  // The term's cost at these poses (in the same units as 1/2 r^T Lambda r of the factors).
  virtual absl::StatusOr<double> Cost(const std::vector<Sim3d>& world_from_node) = 0;
  // Adds its Gauss-Newton normal equations at these poses.
  virtual absl::Status Linearize(const std::vector<Sim3d>& world_from_node,
                                 Sim3NormalEquations* equations) = 0;
};

// Optimises world_from_node in place. fixed_nodes: indices that stay (non-empty, in range). InvalidArgument
// for factors that name unknown nodes, a node paired with itself, non-finite measurements or information,
// or an empty fixed set; poses are left unchanged then. Steps that do not lower the cost are rejected, so the
// result is never worse than the input. extra_terms (not owned, may be empty) are added to the objective;
// their errors are passed on (poses as of the last accepted step).
absl::StatusOr<Sim3PoseGraphSummary> OptimizeSim3PoseGraph(
    const std::vector<RelativeSim3Factor>& factors, const std::vector<int64_t>& fixed_nodes,
    const Sim3PoseGraphOptions& options, std::vector<Sim3d>* world_from_node,
    const std::vector<Sim3GraphTerm*>& extra_terms = {});

// 1/2 sum r^T Lambda r of the factors at these poses (nodes assumed valid).
double Sim3PoseGraphCost(const std::vector<RelativeSim3Factor>& factors,
                         const std::vector<Sim3d>& world_from_node);

}  // namespace hislam
