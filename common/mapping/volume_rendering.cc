#include "common/mapping/volume_rendering.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <cmath>
#include <limits>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

bool FinitePositive(double v) { return std::isfinite(v) && v > 0.0; }

// [rows, count] positions in (0, 1): stratum i is [i, i + 1) / count, at its centre (offset undefined) or
// at offset [rows, count] in (0, 1) inside it.
torch::Tensor Strata(int64_t rows, int64_t count, const torch::Tensor& offset,
                     const torch::TensorOptions& options) {
  const torch::Tensor index = at::arange(count, options).view({1, count});
  if (!offset.defined()) return (index + 0.5) / static_cast<double>(count) + at::zeros({rows, 1}, options);
  return (index + offset) / static_cast<double>(count);
}

}  // namespace

absl::Status VolumeRenderingOptions::Validate() const {
  if (!FinitePositive(bell_width_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("VolumeRenderingOptions.bell_width_m must be finite and > 0, got ", bell_width_m));
  }
  if (!std::isfinite(first_surface_margin_m) || first_surface_margin_m < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("VolumeRenderingOptions.first_surface_margin_m must be finite and >= 0, got ",
                     first_surface_margin_m));
  }
  if (!std::isfinite(min_weight_sum) || min_weight_sum <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("VolumeRenderingOptions.min_weight_sum must be finite and > 0, got ", min_weight_sum));
  }
  return absl::OkStatus();
}

torch::Tensor BellWeights(const torch::Tensor& sdf, double bell_width_m) {
  const torch::Tensor x = sdf / bell_width_m;
  return at::sigmoid(x) * at::sigmoid(-x);  // Eq. (4)
}

absl::StatusOr<RenderedRays> RenderRays(const VolumeRenderingOptions& options, const torch::Tensor& z,
                                        const torch::Tensor& sdf, const torch::Tensor& colour,
                                        const torch::Tensor& normals) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!z.defined() || z.dim() != 2 || z.size(1) < 1)
    return absl::InvalidArgumentError("RenderRays: z must be [R, S]");
  const int64_t rays = z.size(0), samples = z.size(1);
  if (!sdf.defined() || sdf.sizes() != z.sizes()) {
    return absl::InvalidArgumentError("RenderRays: sdf must have the shape of z [R, S]");
  }
  auto is_vector_field = [&](const torch::Tensor& t) {
    return t.dim() == 3 && t.size(0) == rays && t.size(1) == samples && t.size(2) == 3;
  };
  if (!colour.defined() || !is_vector_field(colour)) {
    return absl::InvalidArgumentError("RenderRays: colour must be [R, S, 3]");
  }
  if (normals.defined() && !is_vector_field(normals)) {
    return absl::InvalidArgumentError("RenderRays: normals must be [R, S, 3] (or undefined)");
  }
  if (sdf.device() != z.device() || colour.device() != z.device() ||
      (normals.defined() && normals.device() != z.device())) {
    return absl::InvalidArgumentError("RenderRays: all inputs must be on one device");
  }
  try {
    torch::Tensor w = BellWeights(sdf, options.bell_width_m);
    if (options.mask_beyond_first_surface && samples >= 2) {
      const torch::Tensor s = sdf.detach();
      const torch::Tensor crossing = (s.narrow(1, 0, samples - 1) > 0) & (s.narrow(1, 1, samples - 1) <= 0);
      const torch::Tensor index = at::arange(samples - 1, z.options().dtype(torch::kInt64))
                                      .view({1, samples - 1})
                                      .expand_as(crossing);
      // First crossing per ray (sentinel `samples` where there is none).
      const torch::Tensor first =
          std::get<0>(index.masked_fill(crossing.logical_not(), samples).min(1, true));
      const torch::Tensor has_crossing = first < samples;
      const torch::Tensor z_first =
          z.detach()
              .gather(1, first.clamp_max(samples - 1))
              .masked_fill(has_crossing.logical_not(), std::numeric_limits<double>::infinity());
      w = w * (z.detach() < z_first + options.first_surface_margin_m).to(w.scalar_type());
    }
    const torch::Tensor sum = w.sum(1, /*keepdim=*/true);
    RenderedRays out;
    out.valid = sum.squeeze(1) >= options.min_weight_sum;
    // Invalid rays render zeros (their weights are set to 0 rather than blown up by the normalisation).
    out.weights = w / sum.clamp_min(options.min_weight_sum) * out.valid.unsqueeze(1).to(w.scalar_type());
    out.colour = (out.weights.unsqueeze(-1) * colour).sum(1);  // Eq. (5)
    out.depth = (out.weights * z).sum(1);
    if (normals.defined()) out.normal = (out.weights.unsqueeze(-1) * normals).sum(1);
    return out;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("RenderRays: ", e.what_without_backtrace()));
  }
}

absl::Status DepthSampleOptions::Validate() const {
  if (num_band_samples < 0 || num_uniform_samples < 0 || SamplesPerRay() < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DepthSampleOptions.num_band_samples and num_uniform_samples must be >= 0 with a positive sum, got ",
        num_band_samples, " and ", num_uniform_samples));
  }
  if (!std::isfinite(band_half_width_m) || band_half_width_m < 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DepthSampleOptions.band_half_width_m must be finite and >= 0, got ", band_half_width_m));
  }
  if (!std::isfinite(near_m) || near_m < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("DepthSampleOptions.near_m must be finite and >= 0, got ", near_m));
  }
  if (!std::isfinite(far_m) || !(far_m > near_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("DepthSampleOptions.far_m must be finite and > near_m (", near_m, "), got ", far_m));
  }
  return absl::OkStatus();
}

namespace {

absl::Status CheckSampleInputs(const DepthSampleOptions& options, const torch::Tensor& depth) {
  RETURN_IF_ERROR(options.Validate());
  if (!depth.defined() || depth.dim() != 1 || !depth.is_floating_point()) {
    return absl::InvalidArgumentError("SampleDepthsAlongRays: depth must be a floating point [R] tensor");
  }
  return absl::OkStatus();
}

}  // namespace

torch::Tensor DrawDepthSampleJitter(const DepthSampleOptions& options, int64_t rays,
                                    const torch::TensorOptions& tensor_options,
                                    const at::Generator& generator) {
  if (!options.stratified) return torch::Tensor();
  // Three draws (band, uniform, rays without depth), in this order, so that a generator gives the same
  // numbers whether one call or many draw them.
  std::vector<torch::Tensor> parts;
  for (const int64_t count :
       {options.num_band_samples, options.num_uniform_samples, options.SamplesPerRay()}) {
    if (count == 0) continue;
    parts.push_back(generator.defined()
                        ? at::rand({rays, count}, generator, tensor_options.device(generator.device()))
                        : at::rand({rays, count}, tensor_options));
  }
  return at::cat(parts, 1);
}

absl::StatusOr<torch::Tensor> SampleDepthsAlongRays(const DepthSampleOptions& options,
                                                    const torch::Tensor& depth,
                                                    const at::Generator& generator) {
  RETURN_IF_ERROR(CheckSampleInputs(options, depth));
  try {
    // A seeded generator lives on one device (the map's is a CPU one): draw there, then move.
    torch::Tensor jitter = DrawDepthSampleJitter(options, depth.size(0), depth.options(), generator);
    if (jitter.defined()) jitter = jitter.to(depth.device());
    return SampleDepthsAlongRaysWithJitter(options, depth, jitter);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("SampleDepthsAlongRays: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<torch::Tensor> SampleDepthsAlongRaysWithJitter(const DepthSampleOptions& options,
                                                              const torch::Tensor& depth,
                                                              const torch::Tensor& jitter) {
  RETURN_IF_ERROR(CheckSampleInputs(options, depth));
  const int64_t rays = depth.size(0);
  const int64_t band = options.num_band_samples, uniform = options.num_uniform_samples;
  const int64_t all = options.SamplesPerRay();
  if (options.stratified && (!jitter.defined() || jitter.dim() != 2 || jitter.size(0) != rays ||
                             jitter.size(1) != 2 * all || jitter.device() != depth.device())) {
    return absl::InvalidArgumentError(absl::StrCat("SampleDepthsAlongRays: jitter must be [", rays, ", ",
                                                   2 * all, "] on the depths' device"));
  }
  try {
    const torch::TensorOptions opts = depth.options();
    auto offsets = [&](int64_t start, int64_t count) {
      return options.stratified ? jitter.narrow(1, start, count).to(opts.dtype()) : torch::Tensor();
    };
    const double near = options.near_m, range = options.far_m - options.near_m;
    const torch::Tensor has_depth = (at::isfinite(depth) & (depth > 0)).unsqueeze(1);
    // Rays with a depth estimate: band around it plus uniform samples.
    std::vector<torch::Tensor> parts;
    if (band > 0) {
      const torch::Tensor d = depth.masked_fill(has_depth.squeeze(1).logical_not(), 0.0).unsqueeze(1);
      const torch::Tensor band_offsets =
          (Strata(rays, band, offsets(0, band), opts) * 2.0 - 1.0) * options.band_half_width_m;
      parts.push_back((d + band_offsets).clamp_min(near));
    }
    if (uniform > 0) parts.push_back(near + range * Strata(rays, uniform, offsets(band, uniform), opts));
    const torch::Tensor with_depth = parts.size() == 1 ? parts[0] : at::cat(parts, 1);
    // Rays without one: all samples uniform, so that every ray has the same count.
    const torch::Tensor without_depth = near + range * Strata(rays, all, offsets(all, all), opts);
    return std::get<0>(at::where(has_depth, with_depth, without_depth).sort(1));
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("SampleDepthsAlongRays: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
