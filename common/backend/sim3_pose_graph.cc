#include "common/backend/sim3_pose_graph.h"

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "absl/strings/str_format.h"
#include "common/core/timer.h"

namespace hislam {
namespace {

using Matrix7 = Eigen::Matrix<double, 7, 7>;
using Vector7 = Eigen::Matrix<double, 7, 1>;

Vector7 Residual(const RelativeSim3Factor& f, const std::vector<Sim3d>& poses) {
  return (f.measured_i_from_j.Inverse() * poses[f.i].Inverse() * poses[f.j]).Log();
}

absl::Status CheckProblem(const std::vector<RelativeSim3Factor>& factors, const std::vector<int64_t>& fixed,
                          const std::vector<Sim3d>& poses) {
  const int64_t n = static_cast<int64_t>(poses.size());
  for (size_t k = 0; k < poses.size(); ++k) {
    if (!poses[k].IsValid()) return absl::InvalidArgumentError(absl::StrFormat("pose %d is not finite", k));
  }
  if (fixed.empty()) {
    return absl::InvalidArgumentError(
        "at least one node must be fixed (a Sim(3) pose graph has a 7-DoF gauge)");
  }
  for (const int64_t f : fixed) {
    if (f < 0 || f >= n)
      return absl::InvalidArgumentError(absl::StrFormat("fixed node %d is not in [0, %d)", f, n));
  }
  for (size_t k = 0; k < factors.size(); ++k) {
    const RelativeSim3Factor& f = factors[k];
    if (f.i < 0 || f.i >= n || f.j < 0 || f.j >= n) {
      return absl::InvalidArgumentError(
          absl::StrFormat("factor %d links nodes %d and %d, the graph has %d", k, f.i, f.j, n));
    }
    if (f.i == f.j)
      return absl::InvalidArgumentError(absl::StrFormat("factor %d links node %d to itself", k, f.i));
    if (!f.measured_i_from_j.IsValid()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("factor %d (%d, %d): measurement not finite", k, f.i, f.j));
    }
    if (!f.information.allFinite() || (f.information - f.information.transpose()).cwiseAbs().maxCoeff() >
                                          1e-9 * (1.0 + f.information.cwiseAbs().maxCoeff())) {
      return absl::InvalidArgumentError(
          absl::StrFormat("factor %d (%d, %d): information must be finite and symmetric", k, f.i, f.j));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Sim3PoseGraphOptions::Validate() const {
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("Sim3PoseGraphOptions.max_iterations must be >= 1, got %d", max_iterations));
  }
  if (!(initial_lambda > 0.0) || !std::isfinite(initial_lambda)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Sim3PoseGraphOptions.initial_lambda must be finite and > 0, got %g", initial_lambda));
  }
  if (!(function_tolerance >= 0.0) || !(step_tolerance >= 0.0)) {
    return absl::InvalidArgumentError("Sim3PoseGraphOptions tolerances must be >= 0");
  }
  return absl::OkStatus();
}

double Sim3PoseGraphCost(const std::vector<RelativeSim3Factor>& factors, const std::vector<Sim3d>& poses) {
  double cost = 0.0;
  for (const RelativeSim3Factor& f : factors) {
    const Vector7 r = Residual(f, poses);
    cost += 0.5 * r.dot(f.information * r);
  }
  return cost;
}

void Sim3NormalEquations::AddBlock(int64_t a, int64_t b, const Matrix7& block) {
  auto add = [this](int64_t row, int64_t col, const Matrix7& m) {
    auto [it, inserted] = hessian.try_emplace({row, col}, m);
    if (!inserted) it->second += m;
  };
  add(a, b, block);
  if (a != b) add(b, a, block.transpose());
}

namespace {

// The factors' normal equations at these poses; residual r = Log(Z^-1 T_i^-1 T_j) changes to first order by
// J (delta_j - delta_i) (J_i = -J, J_j = J).
void LinearizeFactors(const std::vector<RelativeSim3Factor>& factors, const std::vector<Sim3d>& poses,
                      Sim3NormalEquations* equations) {
  for (const RelativeSim3Factor& f : factors) {
    const Vector7 r = Residual(f, poses);
    const Matrix7 jacobian =
        Sim3d::InverseLeftJacobian(r) * (f.measured_i_from_j.Inverse() * poses[f.i].Inverse()).Adjoint();
    const Matrix7 jt_lambda = jacobian.transpose() * f.information;
    const Matrix7 h = jt_lambda * jacobian;
    const Vector7 g = jt_lambda * r;
    equations->gradient[f.i] -= g;
    equations->gradient[f.j] += g;
    equations->AddBlock(f.i, f.i, h);
    equations->AddBlock(f.j, f.j, h);
    equations->AddBlock(f.i, f.j, -h);
  }
}

absl::StatusOr<double> TotalCost(const std::vector<RelativeSim3Factor>& factors,
                                 const std::vector<Sim3GraphTerm*>& extra_terms,
                                 const std::vector<Sim3d>& poses) {
  double cost = Sim3PoseGraphCost(factors, poses);
  for (Sim3GraphTerm* term : extra_terms) {
    absl::StatusOr<double> c = term->Cost(poses);
    if (!c.ok()) return c.status();
    cost += *c;
  }
  return cost;
}

}  // namespace

absl::StatusOr<Sim3PoseGraphSummary> OptimizeSim3PoseGraph(const std::vector<RelativeSim3Factor>& factors,
                                                           const std::vector<int64_t>& fixed_nodes,
                                                           const Sim3PoseGraphOptions& options,
                                                           std::vector<Sim3d>* world_from_node,
                                                           const std::vector<Sim3GraphTerm*>& extra_terms) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (world_from_node == nullptr) return absl::InvalidArgumentError("world_from_node is null");
  std::vector<Sim3d>& poses = *world_from_node;
  if (absl::Status s = CheckProblem(factors, fixed_nodes, poses); !s.ok()) return s;
  for (Sim3GraphTerm* term : extra_terms) {
    if (term == nullptr) return absl::InvalidArgumentError("OptimizeSim3PoseGraph: null extra term");
  }
  const Timer timer;

  // Free nodes get consecutive 7-blocks of the normal equations; fixed ones none.
  const int64_t n = static_cast<int64_t>(poses.size());
  std::vector<int64_t> block(n, 0);
  for (const int64_t f : fixed_nodes) block[f] = -1;
  int64_t free_count = 0;
  for (int64_t k = 0; k < n; ++k) {
    if (block[k] == 0) block[k] = free_count++;
  }
  Sim3PoseGraphSummary summary;
  absl::StatusOr<double> initial = TotalCost(factors, extra_terms, poses);
  if (!initial.ok()) return initial.status();
  summary.initial_cost = summary.final_cost = *initial;
  if (free_count == 0 || (factors.empty() && extra_terms.empty())) {
    summary.converged = true;
    summary.seconds = timer.ElapsedSeconds();
    return summary;
  }

  const int64_t dim = 7 * free_count;
  double lambda = options.initial_lambda;
  double cost = summary.initial_cost;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
  bool pattern_analysed = false;
  // Each pass linearises at the current poses; a rejected step raises lambda and solves the same
  // linearisation again. Every solve counts as an iteration.
  while (summary.iterations < options.max_iterations && !summary.converged) {
    Sim3NormalEquations equations(n);
    LinearizeFactors(factors, poses, &equations);
    for (Sim3GraphTerm* term : extra_terms) {
      if (absl::Status s = term->Linearize(poses, &equations); !s.ok()) return s;
    }
    // H delta = -g over the free nodes.
    std::vector<Eigen::Triplet<double>> off_diagonal;
    std::vector<Matrix7> diagonal(free_count, Matrix7::Zero());
    Eigen::VectorXd gradient = Eigen::VectorXd::Zero(dim);
    for (int64_t k = 0; k < n; ++k) {
      if (block[k] >= 0) gradient.segment<7>(7 * block[k]) = equations.gradient[k];
    }
    for (const auto& [nodes, h] : equations.hessian) {
      const int64_t ba = block[nodes.first], bb = block[nodes.second];
      if (ba < 0 || bb < 0) continue;
      if (ba == bb) {
        diagonal[ba] += h;
        continue;
      }
      for (int row = 0; row < 7; ++row) {
        for (int col = 0; col < 7; ++col) off_diagonal.emplace_back(7 * ba + row, 7 * bb + col, h(row, col));
      }
    }
    bool accepted = false;
    while (!accepted && summary.iterations < options.max_iterations) {
      ++summary.iterations;
      std::vector<Eigen::Triplet<double>> triplets = off_diagonal;
      for (int64_t b = 0; b < free_count; ++b) {
        for (int row = 0; row < 7; ++row) {
          for (int col = 0; col < 7; ++col) {
            double value = diagonal[b](row, col);
            // Marquardt's scaling, with a floor so that nodes of rank-deficient information stay solvable.
            if (row == col) value += lambda * std::max(diagonal[b](row, row), 1e-9);
            triplets.emplace_back(7 * b + row, 7 * b + col, value);
          }
        }
      }
      Eigen::SparseMatrix<double> hessian(dim, dim);
      hessian.setFromTriplets(triplets.begin(), triplets.end());
      if (!pattern_analysed) {
        solver.analyzePattern(hessian);
        pattern_analysed = true;
      }
      solver.factorize(hessian);
      if (solver.info() != Eigen::Success) {
        lambda *= 10.0;
        if (lambda > 1e12) {
          summary.converged = true;
          break;
        }
        continue;
      }
      const Eigen::VectorXd step = solver.solve(-gradient);
      std::vector<Sim3d> candidate = poses;
      for (int64_t k = 0; k < n; ++k) {
        if (block[k] >= 0) candidate[k] = Sim3d::Exp(step.segment<7>(7 * block[k])) * poses[k];
      }
      absl::StatusOr<double> new_cost_or = TotalCost(factors, extra_terms, candidate);
      if (!new_cost_or.ok()) return new_cost_or.status();
      const double new_cost = *new_cost_or;
      const bool tiny_step = step.lpNorm<Eigen::Infinity>() <= options.step_tolerance;
      if (std::isfinite(new_cost) && new_cost < cost) {
        const double decrease = cost - new_cost;
        poses.swap(candidate);
        cost = new_cost;
        lambda = std::max(lambda * 0.1, 1e-12);
        accepted = true;
        summary.converged = decrease <= options.function_tolerance * cost || tiny_step;
      } else {
        lambda *= 10.0;
        // Not even a tiny, heavily damped step lowers the cost: the poses are at a minimum.
        if (tiny_step || lambda > 1e12) {
          summary.converged = true;
          break;
        }
      }
    }
  }
  summary.final_cost = cost;
  summary.seconds = timer.ElapsedSeconds();
  return summary;
}

}  // namespace hislam
