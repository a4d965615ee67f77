#include "common/backend/pgba.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/timer.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {
namespace {

using Matrix7 = Eigen::Matrix<double, 7, 7>;
using Vector7 = Eigen::Matrix<double, 7, 1>;

// The first sum of Eq. (6) over the loop edges, as a term of the Sim(3) pose graph. Nodes are the problem's
// keyframes; the term keeps only the keyframes its edges touch ("local" indices below).
class LoopReprojectionTerm : public Sim3GraphTerm {
 public:
  // local_ii, local_jj: the edges' local node indices (host copies kept: Linearize needs them every
  // iteration, and a download per call would wait for the device each time).
  LoopReprojectionTerm(const DenseBaOptions& options, torch::Tensor intrinsics, std::vector<int64_t> nodes,
                       std::vector<int64_t> local_ii, std::vector<int64_t> local_jj,
                       torch::Tensor source_depths, torch::Tensor targets, torch::Tensor weights)
      : options_(options),
        plain_(options),
        intrinsics_(std::move(intrinsics)),
        nodes_(std::move(nodes)),
        host_ii_(std::move(local_ii)),
        host_jj_(std::move(local_jj)),
        local_ii_(at::tensor(host_ii_, torch::kInt64).to(source_depths.device())),
        local_jj_(at::tensor(host_jj_, torch::kInt64).to(source_depths.device())),
        depths_(std::move(source_depths)),
        targets_(std::move(targets)),
        weights_(std::move(weights)) {
    plain_.robust_loss = DenseBaOptions::RobustLoss::kNone;
  }

  absl::StatusOr<double> Cost(const std::vector<Sim3d>& world_from_node) override {
    try {
      const at::NoGradGuard no_grad;
      DenseBaLinearization lin;
      if (absl::Status s = Linearize(world_from_node, plain_, false, &lin); !s.ok()) return s;
      // Robust cost rho(|r|) per pixel, times the pixel's weight (per-coordinate weights averaged by the
      // residual): its IRLS weight rho'(n) / n is what LinearizeDenseBa multiplies the weights by.
      const torch::Tensor square = lin.residuals.square();
      const torch::Tensor n2 = square.sum(-1);
      const torch::Tensor weighted = (lin.weights * square).sum(-1);
      torch::Tensor rho_over_half_n2;  // rho(n) / (n^2 / 2)
      const double k = options_.robust_loss_scale;
      switch (options_.robust_loss) {
        case DenseBaOptions::RobustLoss::kNone:
          rho_over_half_n2 = at::ones_like(n2);
          break;
        case DenseBaOptions::RobustLoss::kCauchy: {
          const torch::Tensor x = n2 / (k * k);
          rho_over_half_n2 = at::where(x > 1e-8, at::log1p(x) / x.clamp_min(1e-8), at::ones_like(x));
          break;
        }
        case DenseBaOptions::RobustLoss::kHuber: {
          const torch::Tensor n = n2.sqrt();
          rho_over_half_n2 = at::where(n > k, k * (2.0 * n - k) / n2.clamp_min(1e-300), at::ones_like(n2));
          break;
        }
      }
      return 0.5 * (weighted * rho_over_half_n2).sum().item<double>();
    } catch (const c10::Error& e) {
      return absl::InternalError(absl::StrCat("PGBA loop term: ", e.what_without_backtrace()));
    }
  }

  absl::Status Linearize(const std::vector<Sim3d>& world_from_node, Sim3NormalEquations* equations) override {
    try {
      const at::NoGradGuard no_grad;
      DenseBaLinearization lin;
      if (absl::Status s = Linearize(world_from_node, options_, true, &lin); !s.ok()) return s;
      const auto float_options = lin.residuals.options();
      const int64_t e = lin.residuals.size(0), p = lin.residuals.size(1);
      // Per node: the tangent map A (6x7) from the left Sim(3) perturbation delta = [v; omega; sigma] of
      // world_from_camera (s R, t) to the left SE(3) perturbation of the rigid camera_from_world P = (R,
      // t)^-1 that the reprojection Jacobians are taken for. To first order Exp(delta) (s R, t) has the rigid
      // part Exp([v + sigma t; omega]) (R, t) (the scale scales the translation too), and a left perturbation
      // eps of (R, t) is the left perturbation -Ad(P) eps of P: A = -Ad(P) [[I, 0, t], [0, I, 0]].
      const int64_t u = static_cast<int64_t>(nodes_.size());
      torch::Tensor maps = at::zeros({u, 6, 7}, torch::kFloat64);
      auto maps_a = maps.accessor<double, 3>();
      for (int64_t k = 0; k < u; ++k) {
        const Sim3d& pose = world_from_node[nodes_[k]];
        const Se3d rigid_world_from_camera(pose.rotation(), pose.translation());
        Eigen::Matrix<double, 6, 7> m = Eigen::Matrix<double, 6, 7>::Zero();
        m.topLeftCorner<3, 3>().setIdentity();
        m.block<3, 3>(3, 3).setIdentity();
        m.block<3, 1>(0, 6) = pose.translation();
        const Eigen::Matrix<double, 6, 7> a = -rigid_world_from_camera.Inverse().Adjoint() * m;
        for (int row = 0; row < 6; ++row)
          for (int col = 0; col < 7; ++col) maps_a[k][row][col] = a(row, col);
      }
      maps = maps.to(float_options);
      const torch::Tensor map_i = maps.index_select(0, local_ii_).unsqueeze(1);  // [E, 1, 6, 7]
      const torch::Tensor map_j = maps.index_select(0, local_jj_).unsqueeze(1);
      torch::Tensor jac_i = at::matmul(lin.jacobian_i, map_i);  // [E, P, 2, 7]
      const torch::Tensor jac_j = at::matmul(lin.jacobian_j, map_j);
      // The source scale also divides the source depth: d_eff = d / s, so d(d_eff)/d(sigma) = -d_eff.
      const torch::Tensor effective =
          EffectiveDepths(world_from_node).index_select(0, local_ii_).view({e, p, 1});
      jac_i = jac_i + at::cat({at::zeros({e, p, 2, 6}, float_options),
                               (-effective * lin.jacobian_disp).unsqueeze(-1)},
                              -1);
      const torch::Tensor jac = at::cat({jac_i, jac_j}, -1).reshape({e, 2 * p, 14});
      const torch::Tensor w = lin.weights.reshape({e, 2 * p, 1});
      const torch::Tensor r = lin.residuals.reshape({e, 2 * p, 1});
      const torch::Tensor weighted_t = (jac * w).transpose(1, 2);
      // Per edge [J^T W J | J^T W r] (14 x 15) in one download.
      const torch::Tensor system = at::cat({at::matmul(weighted_t, jac), at::matmul(weighted_t, r)}, -1)
                                       .to(torch::kCPU, torch::kFloat64)
                                       .contiguous();
      const auto system_a = system.accessor<double, 3>();
      for (int64_t k = 0; k < e; ++k) {
        Eigen::Matrix<double, 14, 14> h;
        Eigen::Matrix<double, 14, 1> b;
        for (int row = 0; row < 14; ++row) {
          b[row] = system_a[k][row][14];
          for (int col = 0; col < 14; ++col) h(row, col) = system_a[k][row][col];
        }
        // r(delta) = r - J delta, so the cost's gradient is -J^T W r.
        const int64_t i = nodes_[host_ii_[k]], j = nodes_[host_jj_[k]];
        equations->gradient[i] -= b.head<7>();
        equations->gradient[j] -= b.tail<7>();
        equations->AddBlock(i, i, h.topLeftCorner<7, 7>());
        equations->AddBlock(j, j, h.bottomRightCorner<7, 7>());
        equations->AddBlock(i, j, h.topRightCorner<7, 7>());
      }
      return absl::OkStatus();
    } catch (const c10::Error& e) {
      return absl::InternalError(absl::StrCat("PGBA loop term: ", e.what_without_backtrace()));
    }
  }

 private:
  // The local nodes' depths divided by their scales [U, h, w].
  torch::Tensor EffectiveDepths(const std::vector<Sim3d>& world_from_node) const {
    std::vector<double> inverse_scales;
    for (const int64_t node : nodes_) inverse_scales.push_back(1.0 / world_from_node[node].scale());
    const torch::Tensor s = at::tensor(inverse_scales, torch::kFloat64).to(depths_.options());
    return depths_ * s.view({-1, 1, 1});
  }

  absl::Status Linearize(const std::vector<Sim3d>& world_from_node, const DenseBaOptions& options,
                         bool with_jacobians, DenseBaLinearization* lin) const {
    std::vector<Se3d> camera_from_world;
    for (const int64_t node : nodes_) {
      const Sim3d& pose = world_from_node[node];
      camera_from_world.push_back(Se3d(pose.rotation(), pose.translation()).Inverse());
    }
    DenseBaProblem problem;
    problem.intrinsics = intrinsics_;
    problem.ii = local_ii_;
    problem.jj = local_jj_;
    problem.targets = targets_;
    problem.weights = weights_;
    DenseBaState state;
    state.poses = lie::Se3ToTensor(camera_from_world, depths_.options());
    state.disps = EffectiveDepths(world_from_node);
    return LinearizeDenseBa(problem, options, state, lin, with_jacobians);
  }

  DenseBaOptions options_;
  DenseBaOptions plain_;  // the same without robust reweighting (for the cost)
  torch::Tensor intrinsics_;
  std::vector<int64_t> nodes_;  // local -> problem index
  std::vector<int64_t> host_ii_, host_jj_;
  torch::Tensor local_ii_, local_jj_;  // the same on the device
  torch::Tensor depths_;  // [U, h, w] at scale 1
  torch::Tensor targets_, weights_;
};

absl::Status CheckEdges(const PgbaEdges& edges, int64_t n, int64_t h, int64_t w, const char* name) {
  if (edges.ii.size() != edges.jj.size()) {
    return absl::InvalidArgumentError(absl::StrCat("RunPgba: ", name, " ii and jj differ in length"));
  }
  const int64_t e = edges.size();
  for (int64_t k = 0; k < e; ++k) {
    if (edges.ii[k] < 0 || edges.ii[k] >= n || edges.jj[k] < 0 || edges.jj[k] >= n ||
        edges.ii[k] == edges.jj[k]) {
      return absl::InvalidArgumentError(
          absl::StrFormat("RunPgba: %s edge %d (%d, %d) is not a pair of the %d "
                          "keyframes",
                          name, k, edges.ii[k], edges.jj[k], n));
    }
  }
  if (e == 0) return absl::OkStatus();
  for (const torch::Tensor& t : {edges.targets, edges.weights}) {
    if (!t.defined() || t.sizes() != c10::IntArrayRef({e, h, w, 2})) {
      return absl::InvalidArgumentError(
          absl::StrCat("RunPgba: ", name, " targets and weights must be [E, h, w, 2]"));
    }
  }
  return absl::OkStatus();
}

// Relative-pose fits of the edges at the current poses (one batch).
absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> FitEdges(
    const PgbaProblem& problem, const PgbaEdges& edges, const RelativePoseFactorOptions& options) {
  if (edges.size() == 0) return std::vector<absl::StatusOr<RelativePoseFactorResult>>();
  const auto index_options = problem.camera_from_world.options().dtype(torch::kInt64);
  const torch::Tensor ii = at::tensor(edges.ii, torch::kInt64).to(index_options.device());
  const torch::Tensor jj = at::tensor(edges.jj, torch::kInt64).to(index_options.device());
  const auto float_options = problem.inverse_depths.options();
  return EstimateRelativePoseFactors(
      problem.intrinsics, problem.inverse_depths.index_select(0, ii), edges.targets.to(float_options),
      edges.weights.to(float_options), problem.camera_from_world.index_select(0, ii),
      problem.camera_from_world.index_select(0, jj), edges.ii, edges.jj, options);
}

}  // namespace

absl::Status PgbaOptions::Validate() const {
  if (absl::Status s = reprojection.Validate(); !s.ok()) return s;
  if (absl::Status s = relative_pose.Validate(); !s.ok()) return s;
  return solver.Validate();
}

absl::StatusOr<PgbaResult> RunPgba(const PgbaProblem& problem, const PgbaOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const Timer timer;
  if (!problem.camera_from_world.defined() || problem.camera_from_world.dim() != 2 ||
      problem.camera_from_world.size(1) != 7 || !problem.inverse_depths.defined() ||
      problem.inverse_depths.dim() != 3 ||
      problem.inverse_depths.size(0) != problem.camera_from_world.size(0)) {
    return absl::InvalidArgumentError("RunPgba: camera_from_world must be [N, 7], inverse_depths [N, h, w]");
  }
  const int64_t n = problem.camera_from_world.size(0);
  const int64_t h = problem.inverse_depths.size(1), w = problem.inverse_depths.size(2);
  if (absl::Status s = CheckEdges(problem.loop_edges, n, h, w, "loop"); !s.ok()) return s;
  if (absl::Status s = CheckEdges(problem.factor_edges, n, h, w, "factor"); !s.ok()) return s;
  if (problem.loop_edges.size() == 0) return absl::InvalidArgumentError("RunPgba: no loop edges");
  try {
    const at::NoGradGuard no_grad;
    absl::StatusOr<std::vector<Se3d>> camera_from_world = lie::Se3FromTensor(problem.camera_from_world);
    if (!camera_from_world.ok()) return camera_from_world.status();
    PgbaResult result;
    for (const Se3d& pose : *camera_from_world) result.world_from_camera.push_back(Sim3d(pose.Inverse()));

    // E+: the relative-pose factors.
    Timer factor_timer;
    absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> fits =
        FitEdges(problem, problem.factor_edges, options.relative_pose);
    if (!fits.ok()) return fits.status();
    std::vector<RelativeSim3Factor> factors;
    for (const auto& fit : *fits) {
      if (fit.ok()) {
        factors.push_back(fit->factor);
      } else {
        ++result.num_failed_factors;
      }
    }
    result.num_factors = static_cast<int64_t>(factors.size());

    // E*: the loop edges that a relative-pose fit accepts, weights normalised by its weighted residual.
    absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> loop_fits =
        FitEdges(problem, problem.loop_edges, options.relative_pose);
    if (!loop_fits.ok()) return loop_fits.status();
    result.factor_seconds = factor_timer.ElapsedSeconds();
    std::vector<int64_t> kept;
    std::vector<double> scales;
    std::map<int64_t, int64_t> local;
    std::vector<int64_t> nodes, local_ii, local_jj;
    auto local_of = [&](int64_t node) {
      auto [it, inserted] = local.try_emplace(node, static_cast<int64_t>(nodes.size()));
      if (inserted) nodes.push_back(node);
      return it->second;
    };
    for (int64_t k = 0; k < problem.loop_edges.size(); ++k) {
      const auto& fit = (*loop_fits)[k];
      if (!fit.ok()) continue;
      kept.push_back(k);
      scales.push_back(options.normalize_loop_weights ? 1.0 / std::max(fit->weighted_residual, 1e-12) : 1.0);
      local_ii.push_back(local_of(problem.loop_edges.ii[k]));
      local_jj.push_back(local_of(problem.loop_edges.jj[k]));
    }
    if (kept.empty()) {
      return absl::FailedPreconditionError(
          absl::StrFormat("RunPgba: none of the %d loop edges has enough valid residuals for a fit",
                          problem.loop_edges.size()));
    }
    result.num_loop_edges = static_cast<int64_t>(kept.size());
    const auto float_options = problem.inverse_depths.options();
    const auto device = float_options.device();
    const torch::Tensor kept_t = at::tensor(kept, torch::kInt64).to(device);
    const torch::Tensor nodes_t = at::tensor(nodes, torch::kInt64).to(device);
    const torch::Tensor scale_t = at::tensor(scales, torch::kFloat64).to(float_options).view({-1, 1, 1, 1});
    LoopReprojectionTerm term(options.reprojection, problem.intrinsics.to(float_options), nodes, local_ii,
                              local_jj, problem.inverse_depths.index_select(0, nodes_t).clone(),
                              problem.loop_edges.targets.to(float_options).index_select(0, kept_t),
                              problem.loop_edges.weights.to(float_options).index_select(0, kept_t) * scale_t);

    absl::StatusOr<double> before = term.Cost(result.world_from_camera);
    if (!before.ok()) return before.status();
    result.reprojection_cost_before = *before;
    result.factor_cost_before = Sim3PoseGraphCost(factors, result.world_from_camera);
    absl::StatusOr<Sim3PoseGraphSummary> summary = OptimizeSim3PoseGraph(
        factors, problem.fixed_nodes, options.solver, &result.world_from_camera, {&term});
    if (!summary.ok()) return summary.status();
    result.solver = *summary;
    absl::StatusOr<double> after = term.Cost(result.world_from_camera);
    if (!after.ok()) return after.status();
    result.reprojection_cost_after = *after;
    result.factor_cost_after = Sim3PoseGraphCost(factors, result.world_from_camera);
    result.seconds = timer.ElapsedSeconds();
    return result;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("RunPgba: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
