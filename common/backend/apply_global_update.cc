#include "common/backend/apply_global_update.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace hislam {

absl::Status ApplyGlobalUpdate(const GlobalUpdate& update, KeyframeBuffer* buffer) {
  if (buffer == nullptr) return absl::InvalidArgumentError("ApplyGlobalUpdate: buffer is null");
  // Validate everything first, so that a failing correction leaves no partial update behind.
  std::vector<int64_t> indices;
  for (const KeyframeCorrection& c : update.corrections) {
    absl::StatusOr<int64_t> index = buffer->IndexOfId(c.keyframe_id);
    if (!index.ok()) {
      return absl::NotFoundError(absl::StrFormat(
          "ApplyGlobalUpdate: keyframe id %d is not in the buffer (removed since?)", c.keyframe_id));
    }
    if (!(c.depth_scale > 0.0) || !std::isfinite(c.depth_scale)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("ApplyGlobalUpdate: keyframe %d has depth scale %g", c.keyframe_id, c.depth_scale));
    }
    if (!c.world_from_camera.AllFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("ApplyGlobalUpdate: keyframe %d pose not finite", c.keyframe_id));
    }
    indices.push_back(*index);
  }
  try {
    const at::NoGradGuard no_grad;
    torch::Tensor disps = buffer->inverse_depths();
    torch::Tensor variances = buffer->depth_variances();
    for (size_t k = 0; k < indices.size(); ++k) {
      const KeyframeCorrection& c = update.corrections[k];
      if (absl::Status s = buffer->SetWorldFromCamera(indices[k], c.world_from_camera); !s.ok()) return s;
      disps[indices[k]].div_(c.depth_scale);
      variances[indices[k]].div_(c.depth_scale * c.depth_scale);
    }
    return absl::OkStatus();
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("ApplyGlobalUpdate: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
