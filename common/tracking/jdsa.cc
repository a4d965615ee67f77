#include "common/tracking/jdsa.h"

#include <ATen/record_function.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

absl::Status Invalid(const std::string& message) {
  return absl::InvalidArgumentError(absl::StrCat("JointDepthScaleAdjust: ", message));
}

bool Finite(double value) { return std::isfinite(value); }

// Bilinear weights of each pixel on a g x g grid of nodes spanning the image corners: [h * w, g * g]
// (all ones for g = 1).
torch::Tensor ScaleBasis(int64_t h, int64_t w, int64_t g, const torch::TensorOptions& opts) {
  auto axis = [&](int64_t n) {
    // Node coordinate of each pixel along one axis, in [0, g - 1], and its hat-function weights [n, g].
    const torch::Tensor u =
        torch::arange(n, opts) * (static_cast<double>(g - 1) / std::max<int64_t>(n - 1, 1));
    const torch::Tensor nodes = torch::arange(g, opts);
    return (1.0 - (u.view({n, 1}) - nodes.view({1, g})).abs()).clamp_min(0.0);
  };
  const torch::Tensor wy = axis(h), wx = axis(w);
  return (wy.view({h, 1, g, 1}) * wx.view({1, w, 1, g})).reshape({h * w, g * g});
}

// [N, P, M + 1]: d(aligned prior)/d(theta) per pixel, i.e. (basis * prior, 1).
torch::Tensor PriorDesign(const torch::Tensor& basis, const torch::Tensor& prior) {
  const int64_t n = prior.size(0), p = prior.size(1);
  return torch::cat({basis.unsqueeze(0) * prior.unsqueeze(-1), torch::ones({n, p, 1}, prior.options())}, -1);
}

// Median ratio start (HI-SLAM2) for the rows of `parameters` that are not finite and have a prior pixel.
void InitializeParameters(const torch::Tensor& disps, const torch::Tensor& prior, const torch::Tensor& valid,
                          torch::Tensor* parameters) {
  const torch::Tensor missing = torch::isfinite(*parameters).all(-1).logical_not() & valid.any(-1);
  if (!missing.any().item<bool>()) return;
  const int64_t m = parameters->size(1) - 1;
  const torch::Tensor rows = missing.nonzero().view({-1}).to(torch::kCPU);
  for (int64_t k = 0; k < rows.numel(); ++k) {
    const int64_t i = rows[k].item<int64_t>();
    const torch::Tensor mask = valid[i];
    const double prior_median = prior[i].masked_select(mask).median().item<double>();
    const double depth_median = disps[i].masked_select(mask).median().item<double>();
    const double scale =
        prior_median > 0.0 && Finite(depth_median / prior_median) ? depth_median / prior_median : 1.0;
    torch::Tensor row = (*parameters)[i];
    row.narrow(0, 0, m).fill_(scale);
    row[m].fill_(0.0);
  }
}

}  // namespace

absl::Status JdsaOptions::Validate() const {
  if (!(prior_weight > 0.0) || !Finite(prior_weight)) return Invalid("prior_weight must be > 0");
  if (iterations < 1) return Invalid("iterations must be >= 1");
  if (scale_grid_size < 1 || scale_grid_size > 8) return Invalid("scale_grid_size must be in [1, 8]");
  if (!(parameter_damping_lm >= 0.0) || !(parameter_damping_ep > 0.0) || !Finite(parameter_damping_lm) ||
      !Finite(parameter_damping_ep)) {
    return Invalid("parameter_damping_lm must be >= 0 and parameter_damping_ep > 0");
  }
  return absl::OkStatus();
}

torch::Tensor AlignedPriorInverseDepths(const torch::Tensor& prior_inverse_depths,
                                        const torch::Tensor& parameters) {
  const int64_t n = prior_inverse_depths.size(0), h = prior_inverse_depths.size(1);
  const int64_t w = prior_inverse_depths.size(2), m = parameters.size(1) - 1;
  const int64_t g = static_cast<int64_t>(std::lround(std::sqrt(static_cast<double>(m))));
  const torch::Tensor basis = ScaleBasis(h, w, g, prior_inverse_depths.options());
  const torch::Tensor design = PriorDesign(basis, prior_inverse_depths.reshape({n, h * w}));
  return (design * parameters.to(design.scalar_type()).unsqueeze(1)).sum(-1).view({n, h, w});
}

absl::Status JointDepthScaleAdjust(const DenseBaProblem& problem, const JdsaPriors& priors,
                                   const DenseBaOptions& ba_options, const JdsaOptions& options,
                                   JdsaState* state, JdsaSummary* summary) {
  RECORD_USER_SCOPE("hislam.jdsa");
  RETURN_IF_ERROR(options.Validate());
  if (state == nullptr) return Invalid("state is null");
  if (!state->disps.defined() || state->disps.dim() != 3) return Invalid("disps must be [N, h, w]");
  const int64_t n = state->disps.size(0), h = state->disps.size(1), w = state->disps.size(2), p = h * w;
  const int64_t m = options.num_parameters();
  const auto opts = state->disps.options();
  if (!priors.inverse_depths.defined() || priors.inverse_depths.sizes() != state->disps.sizes() ||
      priors.inverse_depths.scalar_type() != opts.dtype() ||
      priors.inverse_depths.device() != opts.device()) {
    return Invalid("priors.inverse_depths must match disps in shape, dtype and device");
  }
  if (!priors.valid.defined() || priors.valid.sizes() != state->disps.sizes() ||
      priors.valid.scalar_type() != torch::kBool || priors.valid.device() != opts.device()) {
    return Invalid("priors.valid must be a bool tensor of the shape and device of disps");
  }
  if (!state->prior_parameters.defined() || state->prior_parameters.dim() != 2 ||
      state->prior_parameters.size(0) != n || state->prior_parameters.size(1) != m ||
      state->prior_parameters.scalar_type() != opts.dtype() ||
      state->prior_parameters.device() != opts.device()) {
    return Invalid(absl::StrCat("prior_parameters must be [N, ", m, "] in the dtype and device of disps"));
  }
  try {
    // The BA's own validation of the reprojection problem (shapes, indices, intrinsics).
    // The first iteration's linearisation, taken before anything changes: it also runs the BA's validation of
    // the reprojection problem (shapes, indices, intrinsics), so a bad problem leaves the state untouched.
    DenseBaLinearization first;
    RETURN_IF_ERROR(LinearizeDenseBa(problem, ba_options, DenseBaState{state->poses, state->disps}, &first,
                                     /*with_jacobians=*/true));
    const torch::NoGradGuard no_grad;
    const double alpha = options.prior_weight;
    const torch::Tensor ii = problem.ii;
    const torch::Tensor is_source = torch::zeros({n}, opts).index_fill_(0, ii, 1.0) > 0.5;
    // Priors only count on the keyframes whose depths this problem optimises, and only where finite.
    const torch::Tensor prior = priors.inverse_depths.reshape({n, p});
    const torch::Tensor used =
        priors.valid.reshape({n, p}) & torch::isfinite(prior) & (prior > 0) & is_source.view({n, 1});
    const torch::Tensor v = used.to(opts.dtype());
    const torch::Tensor basis = ScaleBasis(h, w, options.scale_grid_size, opts);
    const torch::Tensor design = PriorDesign(basis, torch::where(used, prior, torch::zeros_like(prior)));
    InitializeParameters(state->disps.reshape({n, p}), prior, used, &state->prior_parameters);
    torch::Tensor damping = torch::full({n, p}, ba_options.depth_damping, opts);
    if (problem.eta.defined()) damping = damping + problem.eta.reshape({n, p});

    JdsaSummary local;
    local.num_keyframes_with_prior = static_cast<int>(used.any(-1).sum().item<int64_t>());
    auto prior_residual = [&]() {
      return torch::where(
          used, (design * state->prior_parameters.unsqueeze(1)).sum(-1) - state->disps.reshape({n, p}),
          torch::zeros({n, p}, opts));
    };
    auto cost = [&](const DenseBaLinearization& lin) {
      const torch::Tensor reprojection = (lin.weights * lin.residuals.square()).sum();
      return 0.5 * (reprojection + alpha * prior_residual().square().sum()).item<double>();
    };
    for (int iter = 0; iter < options.iterations; ++iter) {
      DenseBaLinearization lin = std::move(first);
      if (iter > 0) {
        RETURN_IF_ERROR(
            LinearizeDenseBa(problem, ba_options, DenseBaState{state->poses, state->disps}, &lin, true));
      }
      if (iter == 0) local.initial_cost = cost(lin);
      const torch::Tensor wjz = lin.weights * lin.jacobian_disp;  // [E, P, 2]
      const torch::Tensor c =
          torch::zeros({n, p}, opts).index_add_(0, ii, (wjz * lin.jacobian_disp).sum(-1)) + damping +
          alpha * v;
      const torch::Tensor r_prior = prior_residual();
      // Right-hand sides (negative gradients) of the depths and of theta; Eq. (3)'s prior term gives
      // d(r)/d(d) = -1 and d(r)/d(theta) = design.
      const torch::Tensor b =
          torch::zeros({n, p}, opts).index_add_(0, ii, (wjz * lin.residuals).sum(-1)) + alpha * r_prior;
      const torch::Tensor g_theta = -alpha * (design * r_prior.unsqueeze(-1)).sum(1);  // [N, M]
      // Schur complement on the depths: H_tt - H_td C^-1 H_dt with H_dt = -alpha v design.
      const torch::Tensor vd = design * v.unsqueeze(-1);
      const torch::Tensor h_tt = alpha * torch::matmul(vd.transpose(1, 2), design);
      const torch::Tensor reduced =
          h_tt - alpha * alpha * torch::matmul((vd / c.unsqueeze(-1)).transpose(1, 2), design);
      const torch::Tensor rhs = g_theta + alpha * (vd * (b / c).unsqueeze(-1)).sum(1);

      torch::Tensor system = reduced.to(torch::kFloat64);
      const torch::Tensor diagonal = system.diagonal(0, 1, 2);
      system =
          system + torch::diag_embed(diagonal * options.parameter_damping_lm + options.parameter_damping_ep);
      auto [factor, info] = torch::linalg_cholesky_ex(system);
      // A keyframe whose damped system is still not positive definite (degenerate prior) keeps its theta.
      const torch::Tensor ok = (info == 0) & torch::isfinite(factor).all(-1).all(-1);
      const torch::Tensor safe =
          torch::where(ok.view({n, 1, 1}), factor, torch::eye(m, factor.options()).expand({n, m, m}));
      torch::Tensor d_theta = torch::cholesky_solve(rhs.to(torch::kFloat64).unsqueeze(-1), safe).squeeze(-1);
      d_theta = torch::where(ok.view({n, 1}) & torch::isfinite(d_theta), d_theta, torch::zeros_like(d_theta))
                    .to(opts.dtype());
      const torch::Tensor dz = (b + alpha * v * (design * d_theta.unsqueeze(1)).sum(-1)) / c;
      const torch::Tensor updated =
          (state->disps.reshape({n, p}) + dz).clamp_min(ba_options.min_inverse_depth);
      state->disps.copy_(
          torch::where(is_source.view({n, 1}), updated, state->disps.reshape({n, p})).view({n, h, w}));
      state->prior_parameters.add_(d_theta);
      local.iterations = iter + 1;
    }
    local.prior_information = (alpha * v).view({n, h, w});
    if (summary != nullptr) {
      DenseBaLinearization lin;
      RETURN_IF_ERROR(
          LinearizeDenseBa(problem, ba_options, DenseBaState{state->poses, state->disps}, &lin, false));
      local.final_cost = cost(lin);
      *summary = local;
    }
  } catch (const c10::Error& error) {
    return absl::InternalError(
        absl::StrCat("JointDepthScaleAdjust: torch error: ", error.what_without_backtrace()));
  }
  return absl::OkStatus();
}

}  // namespace hislam
