#include "common/tracking/motion_filter.h"

#include <ATen/record_function.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/camera/projection_tensor.h"
#include "common/core/status_macros.h"

namespace hislam {

absl::Status MotionFilterOptions::Validate() const {
  if (!std::isfinite(flow_threshold) || flow_threshold < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MotionFilterOptions.flow_threshold must be finite and >= 0, got ", flow_threshold));
  }
  if (!std::isfinite(min_total_weight) || min_total_weight < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MotionFilterOptions.min_total_weight must be finite and >= 0, got ", min_total_weight));
  }
  return absl::OkStatus();
}

absl::StatusOr<MotionFilter> MotionFilter::Create(const MotionFilterOptions& options, DenseMatcher* matcher) {
  RETURN_IF_ERROR(options.Validate());
  if (matcher == nullptr) return absl::InvalidArgumentError("MotionFilter::Create: matcher is null");
  return MotionFilter(options, matcher);
}

absl::StatusOr<MotionCheck> MotionFilter::Check(const torch::Tensor& image,
                                                const FrameFeatures* last_keyframe,
                                                const MatchResult* previous) const {
  RECORD_USER_SCOPE("hislam.motion_filter");
  MotionCheck check;
  ASSIGN_OR_RETURN(check.features, matcher_->ComputeFeatures(image));
  if (last_keyframe == nullptr) {
    check.is_candidate = true;
    return check;
  }
  if (last_keyframe->image_height != check.features.image_height ||
      last_keyframe->image_width != check.features.image_width) {
    return absl::InvalidArgumentError(absl::StrCat(
        "MotionFilter::Check: frame is ", check.features.image_width, "x", check.features.image_height,
        " but the last keyframe is ", last_keyframe->image_width, "x", last_keyframe->image_height));
  }
  try {
    const int64_t h = check.features.image_height / 8, w = check.features.image_width / 8;
    const torch::Device device = image.device();
    ASSIGN_OR_RETURN(torch::Tensor grid, PixelGrid(h, w, device, torch::kFloat32));
    MatchRequest request;
    const auto longs = torch::TensorOptions().dtype(torch::kInt64).device(device);
    request.ii = torch::zeros({1}, longs);
    request.jj = torch::ones({1}, longs);
    request.coords = grid.unsqueeze(0);
    if (previous != nullptr && previous->targets.defined() &&
        previous->targets.sizes() == request.coords.sizes()) {
      const torch::Tensor targets = previous->targets.to(grid.options());
      const torch::Tensor confident = previous->weights.to(grid.options()).mean(-1, true) > 0.05;
      const torch::Tensor flow = (targets - request.coords).masked_select(confident).view({-1, 2});
      const torch::Tensor shift =
          flow.size(0) > 0 ? std::get<0>(flow.median(0)) : torch::zeros({2}, grid.options());
      request.coords = torch::where(confident, targets, request.coords + shift);
    }
    ASSIGN_OR_RETURN(check.match, matcher_->Match(request, {last_keyframe, &check.features}));
    // Per-pixel confidence: the mean of both coordinate weights; flow measured from the pixel grid (the
    // identity reprojection), as DROID's filter measures the network's flow estimate.
    const torch::Tensor weight = check.match.weights[0].mean(-1);
    const torch::Tensor flow = (check.match.targets[0] - grid).norm(2, -1);
    const torch::Tensor finite = torch::isfinite(flow) & torch::isfinite(weight);
    const torch::Tensor wf = torch::where(finite, weight, torch::zeros_like(weight));
    const torch::Tensor ff = torch::where(finite, flow, torch::zeros_like(flow));
    const torch::Tensor sums = torch::stack({wf.sum(), (wf * ff).sum()}).to(torch::kCPU, torch::kFloat64);
    check.total_weight = sums[0].item<double>();
    const double weighted = sums[1].item<double>();
    check.mean_flow = check.total_weight >= options_.min_total_weight && check.total_weight > 0.0
                          ? weighted / check.total_weight
                          : 0.0;
    if (!std::isfinite(check.mean_flow)) check.mean_flow = 0.0;
    check.is_candidate = check.mean_flow > options_.flow_threshold;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("MotionFilter::Check: ", e.what_without_backtrace()));
  }
  return check;
}

}  // namespace hislam
