#include "common/backend/relative_pose_factor.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <Eigen/Dense>
#include <cmath>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {
absl::Status RelativePoseFactorOptions::Validate() const {
  if (absl::Status s = ba.Validate(); !s.ok()) return s;
  if (min_observations < 7) {
    return absl::InvalidArgumentError(
        absl::StrFormat("RelativePoseFactorOptions.min_observations must be >= 7, got %d", min_observations));
  }
  if (!(scale_information_from_rotation >= 0.0) || !std::isfinite(scale_information_from_rotation)) {
    return absl::InvalidArgumentError(
        "RelativePoseFactorOptions.scale_information_from_rotation must be finite and >= 0");
  }
  if (!(min_scale_information >= 0.0) || !std::isfinite(min_scale_information)) {
    return absl::InvalidArgumentError(
        "RelativePoseFactorOptions.min_scale_information must be finite and >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> EstimateRelativePoseFactors(
    const torch::Tensor& intrinsics, const torch::Tensor& inverse_depths_i, const torch::Tensor& targets,
    const torch::Tensor& weights, const torch::Tensor& camera_i_from_world,
    const torch::Tensor& camera_j_from_world, const std::vector<int64_t>& ii, const std::vector<int64_t>& jj,
    const RelativePoseFactorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!inverse_depths_i.defined() || inverse_depths_i.dim() != 3) {
    return absl::InvalidArgumentError("EstimateRelativePoseFactors: inverse_depths_i must be [E, h, w]");
  }
  const int64_t e = inverse_depths_i.size(0), h = inverse_depths_i.size(1), w = inverse_depths_i.size(2);
  if (e == 0) return std::vector<absl::StatusOr<RelativePoseFactorResult>>();
  for (const auto& [t, name] : {std::pair{targets, "targets"}, std::pair{weights, "weights"}}) {
    if (!t.defined() || t.sizes() != c10::IntArrayRef({e, h, w, 2})) {
      return absl::InvalidArgumentError(
          absl::StrCat("EstimateRelativePoseFactors: ", name, " must be [E, h, w, 2]"));
    }
  }
  for (const auto& [t, name] : {std::pair{camera_i_from_world, "camera_i_from_world"},
                                std::pair{camera_j_from_world, "camera_j_from_world"}}) {
    if (!t.defined() || t.sizes() != c10::IntArrayRef({e, 7})) {
      return absl::InvalidArgumentError(
          absl::StrCat("EstimateRelativePoseFactors: ", name, " must be [E, 7]"));
    }
  }
  if (static_cast<int64_t>(ii.size()) != e || static_cast<int64_t>(jj.size()) != e) {
    return absl::InvalidArgumentError("EstimateRelativePoseFactors: ii and jj need one entry per edge");
  }
  try {
    // Edge k is its own two-keyframe problem: pose 2k (i) fixed, pose 2k + 1 (j) free, edge 2k -> 2k + 1.
    DenseBaProblem problem;
    problem.intrinsics = intrinsics;
    const auto index_options = inverse_depths_i.options().dtype(torch::kInt64);
    problem.ii = at::arange(e, index_options) * 2;
    problem.jj = problem.ii + 1;
    problem.targets = targets;
    problem.weights = weights;
    DenseBaState state;
    state.poses = at::stack({camera_i_from_world, camera_j_from_world}, 1).reshape({2 * e, 7}).clone();
    state.disps = at::stack({inverse_depths_i, inverse_depths_i}, 1).reshape({2 * e, h, w}).clone();
    // The last iteration's update dT enters the residual formula: run all but one iteration here, linearise,
    // take the last step below. Each edge's pose j gets its own damped 6x6 Gauss-Newton step, batched on the
    // device (one PoseOnlyBundleAdjust over all 2E poses would factorise a dense 6E x 6E system that is
    // block diagonal: measured 17.7 s for 200 edges of 48x64 on 2 CPU cores).
    const torch::Tensor free_rows = problem.jj;
    const torch::Tensor eye = at::eye(6, inverse_depths_i.options().dtype(torch::kFloat64));
    for (int iteration = 0; iteration + 1 < options.ba.iterations; ++iteration) {
      DenseBaLinearization step_lin;
      if (absl::Status s = LinearizeDenseBa(problem, options.ba, state, &step_lin); !s.ok()) return s;
      const torch::Tensor jac = step_lin.jacobian_j.reshape({e, -1, 6});
      const torch::Tensor weighted_jac =
          (jac * step_lin.weights.reshape({e, -1}).unsqueeze(-1)).transpose(1, 2);
      const torch::Tensor normal = at::matmul(weighted_jac, jac).to(torch::kFloat64);
      const torch::Tensor rhs =
          at::matmul(weighted_jac, step_lin.residuals.reshape({e, -1, 1})).to(torch::kFloat64);
      // Levenberg-Marquardt damping as the frontend's pose-only BA (relative lm, additive ep).
      const torch::Tensor damped =
          normal + options.ba.pose_damping_lm * normal * eye + options.ba.pose_damping_ep * eye;
      torch::Tensor step = at::linalg_solve(damped, rhs).squeeze(-1);
      step = at::where(at::isfinite(step), step, at::zeros_like(step)).to(state.poses.scalar_type());
      const torch::Tensor updated =
          lie::Se3Compose(lie::Se3Exp(step), state.poses.index_select(0, free_rows));
      state.poses.index_copy_(0, free_rows, updated);
    }
    DenseBaLinearization lin;
    if (absl::Status s = LinearizeDenseBa(problem, options.ba, state, &lin); !s.ok()) return s;
    // Per edge, on the device: N = J^T Sigma J [E, 6, 6], b = J^T Sigma r [E, 6], the count of weighted
    // coordinates; then the 6x6 solves in float64 on the host.
    const torch::Tensor jac = lin.jacobian_j.reshape({e, -1, 6});
    const torch::Tensor r = lin.residuals.reshape({e, -1});
    const torch::Tensor sigma = lin.weights.reshape({e, -1});
    const torch::Tensor weighted_jac = jac * sigma.unsqueeze(-1);
    const torch::Tensor normal_t =
        at::matmul(weighted_jac.transpose(1, 2), jac).to(torch::kCPU, torch::kFloat64).contiguous();
    const torch::Tensor rhs_t = at::matmul(weighted_jac.transpose(1, 2), r.unsqueeze(-1))
                                    .squeeze(-1)
                                    .to(torch::kCPU, torch::kFloat64)
                                    .contiguous();
    const torch::Tensor count_t = (sigma > 0).sum(1).to(torch::kCPU, torch::kInt64).contiguous();
    const auto normal_a = normal_t.accessor<double, 3>();
    const auto rhs_a = rhs_t.accessor<double, 2>();
    const auto count_a = count_t.accessor<int64_t, 1>();
    // The edges whose 6x6 system is solvable, with what the second pass needs.
    struct Solved {
      Eigen::Matrix<double, 6, 6> normal, normal_inverse;
      Eigen::Matrix<double, 6, 1> step;
    };
    std::vector<absl::StatusOr<RelativePoseFactorResult>> results(
        e, absl::FailedPreconditionError("not estimated"));
    std::vector<std::optional<Solved>> solved(e);
    torch::Tensor steps = at::zeros({e, 6}, torch::kFloat64);
    auto steps_a = steps.accessor<double, 2>();
    for (int64_t k = 0; k < e; ++k) {
      if (count_a[k] < options.min_observations) {
        results[k] = absl::FailedPreconditionError(
            absl::StrFormat("edge (%d, %d): %d valid weighted residuals, fewer than min_observations %d",
                            ii[k], jj[k], count_a[k], options.min_observations));
        continue;
      }
      Solved edge;
      Eigen::Matrix<double, 6, 1> b;
      for (int row = 0; row < 6; ++row) {
        b[row] = rhs_a[k][row];
        for (int col = 0; col < 6; ++col) edge.normal(row, col) = normal_a[k][row][col];
      }
      edge.normal = (0.5 * (edge.normal + edge.normal.transpose())).eval();
      Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(edge.normal);
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || ldlt.vectorD().minCoeff() <= 0.0) {
        results[k] = absl::FailedPreconditionError(
            absl::StrFormat("edge (%d, %d): singular normal matrix", ii[k], jj[k]));
        continue;
      }
      // Residuals r = target - reprojection, reprojection(dT) ~ reprojection + J dT: the last step solves
      // N dT = J^T Sigma r, and J dT - r is the residual after it.
      edge.step = ldlt.solve(b);
      edge.normal_inverse = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
      for (int c = 0; c < 6; ++c) steps_a[k][c] = edge.step[c];
      solved[k] = edge;
    }
    const torch::Tensor step_d = steps.to(jac.device(), jac.scalar_type());
    const torch::Tensor after = at::matmul(jac, step_d.unsqueeze(-1)).squeeze(-1) - r;
    const torch::Tensor weighted_t =
        (after * after * sigma).sum(1).to(torch::kCPU, torch::kFloat64).contiguous();
    const auto weighted_a = weighted_t.accessor<double, 1>();
    absl::StatusOr<std::vector<Se3d>> poses = lie::Se3FromTensor(state.poses);
    if (!poses.ok()) return poses.status();
    for (int64_t k = 0; k < e; ++k) {
      if (!solved[k].has_value()) continue;
      const Solved& edge = *solved[k];
      const int64_t observations = count_a[k];
      double weighted = weighted_a[k];
      if (options.divide_by_redundancy) weighted /= static_cast<double>(observations - 6);
      // Apply the last step (left perturbation of camera_j_from_world, [v; omega]) and form the measurement.
      const Se3d& camera_i = (*poses)[2 * k];
      const Se3d camera_j = Se3d::Exp(edge.step) * (*poses)[2 * k + 1];
      RelativePoseFactorResult result;
      result.observations = observations;
      result.weighted_residual = weighted;
      result.covariance = weighted * edge.normal_inverse;
      result.factor.i = ii[k];
      result.factor.j = jj[k];
      result.factor.measured_i_from_j = Sim3d(camera_i * camera_j.Inverse());
      // Information = Sigma_rel^-1 = N / weighted (a perfect fit would give infinite information: floor it).
      const Eigen::Matrix<double, 6, 6> information = edge.normal / std::max(weighted, 1e-12);
      result.factor.information.setZero();
      result.factor.information.topLeftCorner<6, 6>() = information;
      const Eigen::Vector3d t = result.factor.measured_i_from_j.translation();
      const double length = t.norm();
      double scale_information = options.min_scale_information;
      if (options.scale_information_from_translation && length > 0.0) {
        const Eigen::Vector3d unit = t / length;
        scale_information =
            std::max(scale_information, length * length * unit.dot(information.topLeftCorner<3, 3>() * unit));
      }
      if (options.scale_information_from_rotation > 0.0) {
        scale_information =
            std::max(scale_information, options.scale_information_from_rotation *
                                            information.bottomRightCorner<3, 3>().trace() / 3.0);
      }
      result.factor.information(6, 6) = scale_information;
      results[k] = std::move(result);
    }
    return results;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("EstimateRelativePoseFactors: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<RelativePoseFactorResult> EstimateRelativePoseFactor(
    const torch::Tensor& intrinsics, const torch::Tensor& inverse_depth_i, const torch::Tensor& targets,
    const torch::Tensor& weights, const torch::Tensor& camera_i_from_world,
    const torch::Tensor& camera_j_from_world, int64_t i, int64_t j,
    const RelativePoseFactorOptions& options) {
  if (!inverse_depth_i.defined() || inverse_depth_i.dim() != 2) {
    return absl::InvalidArgumentError("EstimateRelativePoseFactor: inverse_depth_i must be [h, w]");
  }
  // A batch of one; the batch checks the other shapes (an undefined tensor stays undefined and fails there).
  auto one = [](const torch::Tensor& t) { return t.defined() ? t.unsqueeze(0) : t; };
  absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> batch =
      EstimateRelativePoseFactors(intrinsics, one(inverse_depth_i), one(targets), one(weights),
                                  one(camera_i_from_world), one(camera_j_from_world), {i}, {j}, options);
  if (!batch.ok()) return batch.status();
  return std::move(batch->front());
}

}  // namespace hislam
