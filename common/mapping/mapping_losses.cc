#include "common/mapping/mapping_losses.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <cmath>
#include <initializer_list>
#include <string>

#include "absl/strings/str_cat.h"

namespace hislam {
namespace {

// sum(values * mask) / max(sum(mask), 1): a mean over the masked entries that is 0 (not NaN) when the mask is
// empty and needs no host synchronisation. mask is float 0/1 of values' shape.
torch::Tensor MaskedMean(const torch::Tensor& values, const torch::Tensor& mask) {
  return (values * mask).sum() / mask.sum().clamp_min(1.0);
}

// Paper-style double mean: per ray the mean over its masked samples, then the mean over rays with any.
torch::Tensor PerRayMaskedMean(const torch::Tensor& values, const torch::Tensor& mask) {
  const torch::Tensor count = mask.sum(1);
  const torch::Tensor per_ray = (values * mask).sum(1) / count.clamp_min(1.0);
  return MaskedMean(per_ray, (count > 0).to(values.scalar_type()));
}

torch::Tensor SafeUnit(const torch::Tensor& v) {
  return v / (v * v).sum(-1, /*keepdim=*/true).clamp_min(1e-12).sqrt();
}

absl::Status CheckShape(const torch::Tensor& t, const char* name, std::initializer_list<int64_t> shape,
                        bool optional, const torch::Device& device) {
  if (!t.defined()) {
    return optional ? absl::OkStatus()
                    : absl::InvalidArgumentError(absl::StrCat("ComputeMappingLosses: ", name, " is missing"));
  }
  if (t.sizes() != c10::IntArrayRef(shape)) {
    return absl::InvalidArgumentError(absl::StrCat("ComputeMappingLosses: ", name, " has shape ",
                                                   c10::str(t.sizes()), ", expected ",
                                                   c10::str(c10::IntArrayRef(shape))));
  }
  if (t.device() != device) {
    return absl::InvalidArgumentError(absl::StrCat("ComputeMappingLosses: ", name, " is on ",
                                                   t.device().str(), ", expected ", device.str()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status MappingLossOptions::Validate() const {
  const std::pair<const char*, double> weights[] = {{"colour_weight", colour_weight},
                                                    {"depth_weight", depth_weight},
                                                    {"normal_weight", normal_weight},
                                                    {"sdf_weight", sdf_weight},
                                                    {"free_space_weight", free_space_weight}};
  for (const auto& [name, value] : weights) {
    if (!std::isfinite(value) || value < 0.0) {
      return absl::InvalidArgumentError(
          absl::StrCat("MappingLossOptions.", name, " must be finite and >= 0, got ", value));
    }
  }
  if (!std::isfinite(truncation_m) || truncation_m <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MappingLossOptions.truncation_m must be finite and > 0, got ", truncation_m));
  }
  if (!std::isfinite(min_depth_variance) || min_depth_variance <= 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "MappingLossOptions.min_depth_variance must be finite and > 0, got ", min_depth_variance));
  }
  return absl::OkStatus();
}

absl::StatusOr<MappingLosses> ComputeMappingLosses(const MappingLossOptions& options,
                                                   const MappingLossInputs& in) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!in.sample_sdf.defined() || in.sample_sdf.dim() != 2) {
    return absl::InvalidArgumentError("ComputeMappingLosses: sample_sdf must be [R, S]");
  }
  const int64_t rays = in.sample_sdf.size(0), samples = in.sample_sdf.size(1);
  const torch::Device device = in.sample_sdf.device();
  for (const absl::Status& s : {CheckShape(in.sample_depths, "sample_depths", {rays, samples}, false, device),
                                CheckShape(in.rendered_colour, "rendered_colour", {rays, 3}, false, device),
                                CheckShape(in.target_colour, "target_colour", {rays, 3}, false, device),
                                CheckShape(in.rendered_depth, "rendered_depth", {rays}, false, device),
                                CheckShape(in.target_depth, "target_depth", {rays}, false, device),
                                CheckShape(in.depth_variance, "depth_variance", {rays}, true, device),
                                CheckShape(in.rendered_normal, "rendered_normal", {rays, 3}, true, device),
                                CheckShape(in.prior_normal, "prior_normal", {rays, 3}, true, device),
                                CheckShape(in.ray_valid, "ray_valid", {rays}, true, device)}) {
    if (!s.ok()) return s;
  }
  try {
    const auto dtype = in.sample_sdf.scalar_type();
    const torch::Tensor valid = in.ray_valid.defined()
                                    ? in.ray_valid.to(torch::kBool)
                                    : at::ones({rays}, in.sample_sdf.options().dtype(torch::kBool));
    const torch::Tensor has_depth = at::isfinite(in.target_depth) & (in.target_depth > 0);
    // Non-finite targets are replaced before any arithmetic: 0 * NaN would still be NaN in the masked sums.
    const torch::Tensor depth = in.target_depth.masked_fill(has_depth.logical_not(), 0.0).to(dtype);
    MappingLosses out;

    // Eq. (6).
    const torch::Tensor colour_error = (in.rendered_colour - in.target_colour).pow(2).mean(1);
    out.colour = MaskedMean(colour_error, valid.to(dtype));

    // Eq. (7).
    torch::Tensor variance = at::ones({rays}, in.sample_sdf.options());
    if (in.depth_variance.defined()) {
      variance = in.depth_variance.to(dtype).masked_fill(at::isfinite(in.depth_variance).logical_not(), 1.0);
    }
    const torch::Tensor depth_error =
        (in.rendered_depth - depth).pow(2) / variance.clamp_min(options.min_depth_variance);
    out.depth = MaskedMean(depth_error, (has_depth & valid).to(dtype));

    // Eq. (normal), MonoSDF form (see the header).
    if (in.rendered_normal.defined() && in.prior_normal.defined()) {
      const torch::Tensor prior_norm = in.prior_normal.norm(2, -1);
      const torch::Tensor has_prior = at::isfinite(prior_norm) & (prior_norm > 1e-6);
      const torch::Tensor prior =
          SafeUnit(in.prior_normal.masked_fill(has_prior.logical_not().unsqueeze(1), 0.0)).to(dtype);
      const torch::Tensor rendered = SafeUnit(in.rendered_normal);
      const torch::Tensor normal_error = (rendered - prior).abs().sum(1) + (1.0 - (rendered * prior).sum(1));
      out.normal = MaskedMean(normal_error, (has_prior & valid).to(dtype));
    } else {
      out.normal = at::zeros({}, in.sample_sdf.options());
    }

    // Eq. (8) and (9).
    const double tr = options.truncation_m;
    const torch::Tensor d = depth.unsqueeze(1);
    const torch::Tensor ray_has_depth = has_depth.unsqueeze(1);
    const torch::Tensor to_surface = d - in.sample_depths.to(dtype);  // pseudo ground-truth SDF (D - z)
    const torch::Tensor band = ((to_surface.abs() <= tr) & ray_has_depth).to(dtype);
    const torch::Tensor front = ((to_surface > tr) & ray_has_depth).to(dtype);
    out.sdf = PerRayMaskedMean((in.sample_sdf - to_surface).pow(2), band);
    const torch::Tensor fs_residual =
        options.free_space_in_truncation_units ? (in.sample_sdf - tr) / tr : in.sample_sdf - tr;
    out.free_space = PerRayMaskedMean(fs_residual.pow(2), front);

    // Eq. (10).
    out.total = options.colour_weight * out.colour + options.depth_weight * out.depth +
                options.normal_weight * out.normal + options.sdf_weight * out.sdf +
                options.free_space_weight * out.free_space;
    return out;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("ComputeMappingLosses: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
