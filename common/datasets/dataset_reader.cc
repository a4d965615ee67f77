#include "common/datasets/dataset_reader.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace hislam {

absl::Status DatasetOptions::Validate() const {
  if (!std::isfinite(max_association_dt_s) || max_association_dt_s < 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DatasetOptions.max_association_dt_s must be finite and >= 0 s, got ", max_association_dt_s));
  }
  if (stride < 1)
    return absl::InvalidArgumentError(absl::StrCat("DatasetOptions.stride must be >= 1, got ", stride));
  if (max_frames < -1) {
    return absl::InvalidArgumentError(
        absl::StrCat("DatasetOptions.max_frames must be -1 (no limit) or >= 0, got ", max_frames));
  }
  if (!std::isfinite(fps) || fps <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("DatasetOptions.fps must be finite and > 0 Hz, got ", fps));
  }
  if (!std::isfinite(depth_units_per_meter) || depth_units_per_meter < 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DatasetOptions.depth_units_per_meter must be finite and >= 0 (0 = format default), got ",
        depth_units_per_meter));
  }
  return absl::OkStatus();
}

}  // namespace hislam
