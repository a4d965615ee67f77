#include "common/eval/view_coverage.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/camera/distortion.h"

namespace hislam {

absl::Status ViewCoverageOptions::Validate() const {
  if (!(depth_tolerance_m >= 0.0) || !std::isfinite(depth_tolerance_m)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "ViewCoverageOptions.depth_tolerance_m must be finite and >= 0, got %g", depth_tolerance_m));
  }
  if (!(relative_depth_tolerance >= 0.0) || !std::isfinite(relative_depth_tolerance)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ViewCoverageOptions.relative_depth_tolerance must be finite and >= 0, got %g",
                        relative_depth_tolerance));
  }
  if (!(min_depth_m > 0.0) || !std::isfinite(min_depth_m)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ViewCoverageOptions.min_depth_m must be finite and > 0, got %g", min_depth_m));
  }
  if (view_stride < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ViewCoverageOptions.view_stride must be >= 1, got %d", view_stride));
  }
  return absl::OkStatus();
}

ViewCoverage::ViewCoverage(std::vector<Eigen::Vector3d> points, const ViewCoverageOptions& options)
    : points_(std::move(points)), options_(options), observed_(points_.size(), false) {}

absl::Status ViewCoverage::AddView(const CameraCalibration& calibration, const Se3d& world_from_camera,
                                   const DepthImage& depth) {
  if (absl::Status status = calibration.Validate(); !status.ok()) return status;
  if (depth.width != calibration.width || depth.height != calibration.height ||
      depth.meters.size() != static_cast<size_t>(depth.width) * depth.height) {
    return absl::InvalidArgumentError(absl::StrFormat("depth image is %dx%d, the calibration %dx%d",
                                                      depth.width, depth.height, calibration.width,
                                                      calibration.height));
  }
  if (!world_from_camera.AllFinite()) {
    return absl::InvalidArgumentError("view pose is not finite");
  }
  const Se3d camera_from_world = world_from_camera.Inverse();
  const bool distorted = !calibration.distortion.IsZero();
  // Beyond this normalised radius the distortion polynomial folds back: such points have no unique pixel.
  const double max_radius = distorted ? MonotonicDistortionRadius(calibration.distortion) : 0.0;
  for (size_t k = 0; k < points_.size(); ++k) {
    if (observed_[k]) continue;
    const Eigen::Vector3d p = camera_from_world * points_[k];
    const double z = p.z();
    if (!(z > options_.min_depth_m)) continue;
    Eigen::Vector2d normalized(p.x() / z, p.y() / z);
    if (distorted) {
      if (normalized.norm() >= max_radius) continue;
      normalized = Distort(normalized, calibration.distortion);
    }
    const Eigen::Vector2d pixel = NormalizedToPixel(normalized, calibration.intrinsics);
    // Pixel centres sit at integer coordinates: the nearest pixel is the rounded coordinate.
    const double u = std::round(pixel.x()), v = std::round(pixel.y());
    if (!(u >= 0.0 && v >= 0.0 && u < calibration.width && v < calibration.height)) continue;
    const float measured = depth.at(static_cast<int>(u), static_cast<int>(v));
    if (!(measured > 0.0f) || !std::isfinite(measured)) continue;
    const double tolerance = options_.depth_tolerance_m + options_.relative_depth_tolerance * z;
    if (std::abs(static_cast<double>(measured) - z) <= tolerance) {
      observed_[k] = true;
      ++num_observed_;
    }
  }
  ++num_views_;
  return absl::OkStatus();
}

absl::StatusOr<std::vector<bool>> ObservedPoints(const std::vector<Eigen::Vector3d>& points,
                                                 DatasetReader& reader, const ViewCoverageOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  ViewCoverage coverage(points, options);
  int64_t index = 0;
  while (true) {
    absl::StatusOr<std::optional<Frame>> frame = reader.Next();
    if (!frame.ok()) {
      return absl::Status(frame.status().code(),
                          absl::StrCat("reading view ", index, ": ", frame.status().message()));
    }
    if (!frame->has_value()) break;
    const Frame& f = **frame;
    if (index++ % options.view_stride != 0 || !f.depth.has_value() || !f.world_from_camera.has_value())
      continue;
    if (absl::Status status = coverage.AddView(reader.calibration(), *f.world_from_camera, *f.depth);
        !status.ok()) {
      return absl::Status(status.code(), absl::StrCat(f.source, ": ", status.message()));
    }
  }
  if (coverage.num_views() == 0) {
    return absl::FailedPreconditionError(
        "no frame of the dataset has both a depth image and a ground-truth pose: nothing to test visibility "
        "against");
  }
  return coverage.observed();
}

}  // namespace hislam
