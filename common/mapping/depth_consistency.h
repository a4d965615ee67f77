// Multi-view consistency of keyframe depths: which depths the mapper may trust.
//
// The tracker's dense BA leaves a share of its 1/8-resolution depths wrong (texture-less walls, occlusion
// boundaries, pixels seen by one keyframe only): on the synthetic demo room 17-20 % of them are more than
// 10 % off the true depth, and mapped as they are they become floating surfaces in the mesh. A wrong depth
// rarely agrees with what the neighbouring keyframes estimated for the same surface, so, as DROID-SLAM does
// before it fuses depths into a point cloud, a depth is kept only when enough neighbours see its point at the
// depth they estimated themselves.
//
// For keyframe i and each neighbour j within neighbour_radius in buffer order, the pixel's point (from depth
// d_i) is moved into camera j, projected, and j's own depth is sampled there (bilinearly; every tap with
// weight must be a valid depth, so samples across a hole, an edge of the valid region or the border fail). The view agrees when
// |d_j(q) - z_j| <= max_relative_difference * z_j with z_j the point's depth in camera j. A depth is
// consistent when at least min_consistent_views views agree, or all of them when the keyframe has fewer
// neighbours than that (a single keyframe keeps all its depths: there is no evidence against them).
//
// Measured (hislam_run, the demo room at 320x240, all 300 frames, tracker poses and depths, mesh against the
// full ground-truth room): without the check accuracy 5.94 cm, completion ratio 48.3 %, precision 80.1 %;
// with the defaults (one agreeing view within 10 %) 3.07 cm, 39.3 %, 91.2 %. The check trades completeness
// for accuracy: the depths it drops leave holes that only depth priors (issue 6) fill.
//
// Everything runs on tensors on the depths' device (one batched projection over all keyframe pairs).
#pragma once

#include <torch/types.h>

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/geometry/se3.h"

namespace hislam {

struct DepthConsistencyOptions {
  // Keyframes on each side (in the order given) that are compared with a keyframe, 1-16. Default 2 (the
  // tracker's temporal neighbours).
  int neighbour_radius = 2;
  // A neighbour agrees when its depth at the projection is within this fraction of the point's depth in
  // the neighbour. Default 0.1. (Demo room, 300 frames: 17 % of the tracker depths are more than 10 % off the
  // true depth; one view within 0.1 keeps 83 % of the depths, of which 5.6 % are; within 0.05: 78 % / 3.3 %;
  // two views within 0.05: 63 % / 1.5 %.)
  double max_relative_difference = 0.1;
  // Agreeing neighbours a depth needs (capped at the neighbours the keyframe has). Default 1; 0 keeps all.
  int min_consistent_views = 1;

  absl::Status Validate() const;
};

// world_from_camera: N keyframe poses; depths [N, h, w] float (0 or non-finite: invalid) in the poses' units;
// intrinsics: the camera at the depth resolution h x w. Returns [N, h, w] int64: per depth, the number of
// neighbours that agree with it (0 where the depth is invalid). InvalidArgument for mismatched shapes.
absl::StatusOr<torch::Tensor> CountConsistentViews(const std::vector<Se3d>& world_from_camera,
                                                   const torch::Tensor& depths,
                                                   const PinholeIntrinsics& intrinsics,
                                                   const DepthConsistencyOptions& options);

// [N, h, w] bool: the depths that pass the rule in the file comment (false where the depth is invalid).
absl::StatusOr<torch::Tensor> ConsistentDepthMask(const std::vector<Se3d>& world_from_camera,
                                                  const torch::Tensor& depths,
                                                  const PinholeIntrinsics& intrinsics,
                                                  const DepthConsistencyOptions& options);

}  // namespace hislam
