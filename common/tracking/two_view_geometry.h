// Relative pose and depth of two views from dense correspondences: the essential matrix by RANSAC over
// 8-point samples, the decomposition with the cheirality test, robust Levenberg-Marquardt on the Sampson
// distance over (R, t) from several distinct hypotheses (the one with the most parallax among the nearly
// cheapest wins), and per-pixel triangulation. The frontend uses it to start the warm-up BA (HI-SLAM Sec.
// III-A) from a global two-view solution instead of identity poses and constant depth.
//
// Why: from identity poses the dense BA of the first keyframes can settle in the rotation/translation
// (bas-relief) ambiguity of small baselines: on a synthetic room (seed 11) the warm-up estimated 5-6 degrees
// of rotation per keyframe where 7-9 were true, with the translation reversed, and never recovered. The
// epipolar constraint solved linearly has no such local minimum.
//
// Per-pixel work (the design matrix, Sampson errors, triangulation) is on host tensors whatever the inputs'
// device (a few thousand correspondences: on a GPU its small ops only cost launches); the 9x9 and 3x3
// decompositions are on the host (Eigen). The depth comes back on the inputs' device.
#pragma once

#include <torch/types.h>

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry/se3.h"

namespace hislam {

struct TwoViewOptions {
  // Correspondences whose confidence (the smaller of the two coordinate weights) is below this are not
  // used. Default 0.1.
  double min_confidence = 0.1;
  // Fewer usable correspondences than this (or fewer inliers after the robust fit) fail. Default 64.
  int64_t min_correspondences = 64;
  // Random 8-point hypotheses (RANSAC) scored on all correspondences. Deterministic (fixed seed). Default
  // 256.
  int hypotheses = 256;
  // The cheapest hypotheses with distinct rotations (more than 2 degrees apart) that each start a robust
  // refinement. Default 6.
  int starts = 6;
  // Refined solutions whose truncated cost is within this fraction of the cheapest count as equally good;
  // of those the one with the most parallax is kept. Why: with about a hundred confident matches of a
  // sideways-moving, yawing camera (the two-lap room seed 11, keyframes 0-3, 25 degrees and 0.49 m apart)
  // the true pose and a wrong one with 17 degrees and 1.2 px of parallax differed by 3-13 % in cost either
  // way, depending only on how the frames were compressed. Default 0.2.
  double ambiguity_cost_margin = 0.2;
  // Levenberg-Marquardt iterations of each stage (Cauchy, then truncated) of the robust refinement on the
  // essential manifold. Default 20.
  int iterations = 20;
  // Scale of the Cauchy weight on the Sampson distance, in pixels of the correspondences' image (1/8
  // resolution in the frontend). Inliers are within 3 scales. Default 0.5.
  double robust_scale_pixels = 0.5;
  // Median parallax (pixels, after removing the estimated rotation) below which the translation is not
  // observable (pure rotation, too short a baseline): the estimate fails with FailedPrecondition. Default 1.0.
  double min_parallax_pixels = 1.0;
  // Triangulated points whose ray angle is below this get no depth (filled with the median). Degrees,
  // default 0.25.
  double min_triangulation_angle_degrees = 0.25;

  absl::Status Validate() const;
};

struct TwoViewGeometry {
  // x_second = R x_first + t with |t| = 1 (the monocular scale is free).
  Se3d second_from_first;
  // [h, w] inverse depth of the first view's pixels in units of the baseline; pixels without a reliable
  // triangulation (outliers, small angles, behind a camera) hold the median of the others.
  torch::Tensor inverse_depth;
  torch::Tensor triangulated;  // [h, w] bool: the pixels that were triangulated
  int64_t correspondences = 0;  // used in the fit
  int64_t inliers = 0;          // within 3 robust scales of the final essential matrix
  double median_parallax_pixels = 0.0;
};

// targets: [h, w, 2] location in the second view of each pixel (u, v) of the first view's grid; weights:
// [h, w, 2] confidences in [0, 1]; intrinsics: [4] (fx, fy, cx, cy) of that grid's resolution (both views).
// InvalidArgument for bad shapes; FailedPrecondition when the translation is not observable (see
// min_parallax_pixels) or there are too few correspondences: the caller then keeps its other initialisation.
absl::StatusOr<TwoViewGeometry> EstimateTwoViewGeometry(const torch::Tensor& targets,
                                                        const torch::Tensor& weights,
                                                        const torch::Tensor& intrinsics,
                                                        const TwoViewOptions& options);

}  // namespace hislam
