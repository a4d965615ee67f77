#include "common/backend/relative_pose_factor.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <Eigen/Dense>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace hislam {
namespace {

Se3d PoseFromTensor(const torch::Tensor& pose) {
  const torch::Tensor p = pose.to(torch::kCPU, torch::kFloat64).contiguous();
  const double* v = p.data_ptr<double>();
  return Se3d(Eigen::Quaterniond(v[6], v[3], v[4], v[5]).normalized(), Eigen::Vector3d(v[0], v[1], v[2]));
}

}  // namespace

absl::Status RelativePoseFactorOptions::Validate() const {
  if (absl::Status s = ba.Validate(); !s.ok()) return s;
  if (min_observations < 7) {
    return absl::InvalidArgumentError(
        absl::StrFormat("RelativePoseFactorOptions.min_observations must be >= 7, got %d", min_observations));
  }
  if (!(min_scale_information >= 0.0) || !std::isfinite(min_scale_information)) {
    return absl::InvalidArgumentError(
        "RelativePoseFactorOptions.min_scale_information must be finite and >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<RelativePoseFactorResult> EstimateRelativePoseFactor(
    const torch::Tensor& intrinsics, const torch::Tensor& inverse_depth_i, const torch::Tensor& targets,
    const torch::Tensor& weights, const torch::Tensor& camera_i_from_world,
    const torch::Tensor& camera_j_from_world, int64_t i, int64_t j,
    const RelativePoseFactorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!inverse_depth_i.defined() || inverse_depth_i.dim() != 2) {
    return absl::InvalidArgumentError("EstimateRelativePoseFactor: inverse_depth_i must be [h, w]");
  }
  const int64_t h = inverse_depth_i.size(0), w = inverse_depth_i.size(1);
  for (const auto& [t, name] : {std::pair{targets, "targets"}, std::pair{weights, "weights"}}) {
    if (!t.defined() || t.sizes() != c10::IntArrayRef({h, w, 2})) {
      return absl::InvalidArgumentError(
          absl::StrCat("EstimateRelativePoseFactor: ", name, " must be [h, w, 2]"));
    }
  }
  for (const auto& [t, name] : {std::pair{camera_i_from_world, "camera_i_from_world"},
                                std::pair{camera_j_from_world, "camera_j_from_world"}}) {
    if (!t.defined() || t.sizes() != c10::IntArrayRef({7})) {
      return absl::InvalidArgumentError(absl::StrCat("EstimateRelativePoseFactor: ", name, " must be [7]"));
    }
  }
  try {
    // A two-keyframe problem: pose 0 (i) fixed, pose 1 (j) free, one edge 0 -> 1.
    DenseBaProblem problem;
    problem.intrinsics = intrinsics;
    const auto index_options = inverse_depth_i.options().dtype(torch::kInt64);
    problem.ii = at::zeros({1}, index_options);
    problem.jj = at::ones({1}, index_options);
    problem.targets = targets.unsqueeze(0);
    problem.weights = weights.unsqueeze(0);
    DenseBaState state;
    state.poses = at::stack({camera_i_from_world, camera_j_from_world}).clone();
    state.disps = at::stack({inverse_depth_i, inverse_depth_i}).clone();
    // The last iteration's update dT enters the residual formula: run all but one iteration, linearise, take
    // the last step here.
    DenseBaOptions ba = options.ba;
    if (ba.iterations > 1) {
      ba.iterations -= 1;
      if (absl::Status s = PoseOnlyBundleAdjust(problem, {1}, ba, &state); !s.ok()) return s;
    }
    DenseBaLinearization lin;
    if (absl::Status s = LinearizeDenseBa(problem, options.ba, state, &lin); !s.ok()) return s;
    // [P*2, 6] Jacobian of the reprojection w.r.t. pose j, residuals and weights as columns, in float64 on
    // the host: 6x6 normal equations.
    const torch::Tensor jacobian =
        lin.jacobian_j.reshape({-1, 6}).to(torch::kCPU, torch::kFloat64).contiguous();
    const torch::Tensor residual = lin.residuals.reshape({-1}).to(torch::kCPU, torch::kFloat64).contiguous();
    const torch::Tensor weight = lin.weights.reshape({-1}).to(torch::kCPU, torch::kFloat64).contiguous();
    const int64_t rows = residual.numel();
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>> jac(
        jacobian.data_ptr<double>(), rows, 6);
    const Eigen::Map<const Eigen::VectorXd> r(residual.data_ptr<double>(), rows);
    const Eigen::Map<const Eigen::VectorXd> sigma(weight.data_ptr<double>(), rows);
    int64_t observations = 0;
    for (int64_t k = 0; k < rows; ++k) observations += (sigma[k] > 0.0 && std::isfinite(sigma[k])) ? 1 : 0;
    if (observations < options.min_observations) {
      return absl::FailedPreconditionError(
          absl::StrFormat("edge (%d, %d): %d valid weighted residuals, fewer than min_observations %d", i, j,
                          observations, options.min_observations));
    }
    const Eigen::Matrix<double, 6, 6> normal = jac.transpose() * sigma.asDiagonal() * jac;
    const Eigen::Matrix<double, 6, 1> rhs = jac.transpose() * sigma.asDiagonal() * r;
    Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(normal);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || ldlt.vectorD().minCoeff() <= 0.0) {
      return absl::FailedPreconditionError(absl::StrFormat("edge (%d, %d): singular normal matrix", i, j));
    }
    // Residuals r = target - reprojection, reprojection(dT) ~ reprojection + J dT: the last step solves
    // N dT = J^T Sigma r, and J dT - r is the residual after it.
    const Eigen::Matrix<double, 6, 1> step = ldlt.solve(rhs);
    const Eigen::VectorXd after = jac * step - r;
    double weighted = after.dot(sigma.asDiagonal() * after);
    if (options.divide_by_redundancy) weighted /= static_cast<double>(observations - 6);
    const Eigen::Matrix<double, 6, 6> normal_inverse = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());

    // Apply the last step (left perturbation of camera_j_from_world, [v; omega]) and form the measurement.
    const Se3d camera_i = PoseFromTensor(state.poses[0]);
    const Se3d camera_j = Se3d::Exp(step) * PoseFromTensor(state.poses[1]);
    RelativePoseFactorResult result;
    result.observations = observations;
    result.weighted_residual = weighted;
    result.covariance = weighted * normal_inverse;
    result.factor.i = i;
    result.factor.j = j;
    result.factor.measured_i_from_j = Sim3d(camera_i * camera_j.Inverse());
    // Information = Sigma_rel^-1 = N / weighted (a perfect fit would give infinite information: floor it).
    const Eigen::Matrix<double, 6, 6> information = normal / std::max(weighted, 1e-12);
    result.factor.information.setZero();
    result.factor.information.topLeftCorner<6, 6>() = 0.5 * (information + information.transpose());
    const Eigen::Vector3d t = result.factor.measured_i_from_j.translation();
    const double length = t.norm();
    double scale_information = options.min_scale_information;
    if (length > 0.0) {
      const Eigen::Vector3d unit = t / length;
      scale_information =
          std::max(scale_information, length * length * unit.dot(information.topLeftCorner<3, 3>() * unit));
    }
    result.factor.information(6, 6) = scale_information;
    return result;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("EstimateRelativePoseFactor: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
