// Which ground-truth surface points a sequence observes, for scoring completion on the part of a scene the
// camera saw (the culled ground truth of Co-SLAM / GO-Surf style evaluations) next to the whole-mesh figure
// of the iMAP / NICE-SLAM protocol. A trajectory that never looks at the ceiling cannot reconstruct it; the
// whole-mesh completion then says more about the trajectory than about the map.
//
// A point counts as observed when, in at least one view, it projects inside the image in front of the camera
// and the view's ground-truth depth at its (nearest) pixel agrees with the point's depth within
// depth_tolerance_m + relative_depth_tolerance * depth: that rejects points hidden behind other surfaces.
// Depth is the optical-axis z, as DepthImage stores it; distortion is applied when projecting.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/datasets/dataset_reader.h"
#include "common/geometry/se3.h"

namespace hislam {

struct ViewCoverageOptions {
  // Occlusion test: |z_point - depth(pixel)| <= depth_tolerance_m + relative_depth_tolerance * z_point.
  // 3 cm + 1 % covers the depth rounding of 16-bit PNGs, the nearest-pixel lookup at grazing angles and the
  // evaluator's 5 cm threshold scale. >= 0 each.
  double depth_tolerance_m = 0.03;
  double relative_depth_tolerance = 0.01;
  // Points closer than this to the camera plane are not observed (the depth sensor's / renderer's near
  // limit). > 0.
  double min_depth_m = 0.05;
  // Use every view_stride-th frame of a dataset (1 = all). >= 1.
  int view_stride = 1;

  absl::Status Validate() const;
};

class ViewCoverage {
 public:
  // The points are copied; options must be valid (checked by the factory below, programmer error here).
  ViewCoverage(std::vector<Eigen::Vector3d> points, const ViewCoverageOptions& options);

  // Marks the points this view observes. The depth image must have the calibration's size and the pose
  // must be finite (InvalidArgument otherwise, nothing marked).
  absl::Status AddView(const CameraCalibration& calibration, const Se3d& world_from_camera,
                       const DepthImage& depth);

  const std::vector<bool>& observed() const { return observed_; }
  int64_t num_observed() const { return num_observed_; }
  int64_t num_views() const { return num_views_; }

 private:
  std::vector<Eigen::Vector3d> points_;
  ViewCoverageOptions options_;
  std::vector<bool> observed_;
  int64_t num_observed_ = 0;
  int64_t num_views_ = 0;
};

// Reads every view_stride-th frame of `reader` (which must yield depth and ground-truth poses) and returns
// the per-point observed flags. Frames without depth or pose are skipped; FailedPrecondition when no frame
// has both, errors of the reader are passed on with the frame named.
absl::StatusOr<std::vector<bool>> ObservedPoints(const std::vector<Eigen::Vector3d>& points,
                                                 DatasetReader& reader,
                                                 const ViewCoverageOptions& options = {});

}  // namespace hislam
