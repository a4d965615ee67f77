// Joint depth and scale adjustment (HI-SLAM Sec. III-A, Eq. (3)): with the camera poses held fixed, the
// inverse depths d_i of the keyframes and the scale s_i and offset o_i of each keyframe's monocular depth
// prior are refined together,
//
//   min_{d, s, o}  sum_edges sum_p r^T W r  +  alpha sum_i sum_p (s_i(p) * prior_i(p) + o_i - d_i(p))^2,
//
// the first term the dense reprojection of DenseBundleAdjust (same targets, weights, robust loss and depth
// damping), the second the depth-prior factor of Eq. (2) in inverse depth. Why poses are fixed: the paper
// found that priors with a scale that varies between views pull the pose scale away when optimised with
// the poses; with the poses fixed, the prior scales align to the system's scale instead.
//
// Structure. With fixed poses, each pixel's reprojection depends on its own inverse depth only, and each
// keyframe's prior parameters theta_i = (s_i nodes, o_i) couple only to that keyframe's pixels. So one
// Gauss-Newton step eliminates the per-pixel depths (diagonal) and leaves one small dense system per keyframe
// (size scale_grid_size^2 + 1), all solved batched on the device in float64: no host round trip.
//
// Scale grid. scale_grid_size = 1 is the paper (one scale per keyframe); 2 is HI-SLAM2's 2x2 grid of scales
// interpolated bilinearly over the image, which absorbs priors whose scale drifts across the image.
//
// Initialisation. Keyframes whose parameters are not finite (NaN = not yet estimated) start from the
// median ratio s = median(d) / median(prior) over pixels with a prior, o = 0 (HI-SLAM2).
#pragma once

#include <torch/types.h>

#include <cstdint>

#include "absl/status/status.h"
#include "common/tracking/dense_ba.h"

namespace hislam {

struct JdsaOptions {
  // alpha of Eq. (3): weight of one pixel's squared prior residual (1/m of inverse depth, squared) in the
  // units of the reprojection term's scaled information (DenseBaOptions::weight_scale x confidence per 1/8
  // pixel squared). HI-SLAM2: 0.001 on Replica, 0.01 on ScanNet, with DROID's weight scale of 0.001, as here.
  double prior_weight = 1e-3;
  // Gauss-Newton iterations per call (each relinearises the reprojection). Default 1: the frontend calls
  // it once per update step, alternating with the BA (paper: "in each iteration, we alternate").
  int iterations = 1;
  // Side of the grid of prior scales per keyframe (1 = the paper's single scale; 2 = HI-SLAM2's 2x2).
  int scale_grid_size = 1;
  // Relative Levenberg-Marquardt damping of each keyframe's reduced prior-parameter system, and an absolute
  // floor, so that a keyframe whose prior pixels all lie in one point of the grid still solves.
  double parameter_damping_lm = 1e-6;
  double parameter_damping_ep = 1e-12;

  int num_parameters() const { return scale_grid_size * scale_grid_size + 1; }
  absl::Status Validate() const;
};

// The depth priors of the N keyframes of a DenseBaProblem.
struct JdsaPriors {
  torch::Tensor inverse_depths;  // [N, h, w] monocular prior as inverse depth (relative scale)
  torch::Tensor valid;           // [N, h, w] bool: pixels that have a prior (false rows: keyframe without)
};

struct JdsaState {
  torch::Tensor poses;  // [N, 7] camera_from_world, read only
  torch::Tensor disps;  // [N, h, w] inverse depths, updated in place
  // [N, scale_grid_size^2 + 1]: the scale nodes (row-major over the grid) then the offset, in the dtype and
  // on the device of disps; updated in place. Non-finite rows are initialised (see the file comment).
  torch::Tensor prior_parameters;
};

struct JdsaSummary {
  int iterations = 0;
  int num_keyframes_with_prior = 0;  // sources of an edge with at least one prior pixel
  // 0.5 (reprojection + prior) cost before the first and after the last update (scaled units).
  double initial_cost = 0.0;
  double final_cost = 0.0;
  // [N, h, w]: the prior's information added to each inverse depth (alpha where a prior was used, else 0),
  // in the units of DenseBaSummary::depth_variance's inverse, for the caller to combine with the BA marginal.
  torch::Tensor prior_information;
};

// One JDSA call over the keyframes that are sources of problem's edges (their depths are refined; poses of
// all keyframes stay fixed). problem.pose_begin/pose_end are ignored. InvalidArgument for shape, dtype or
// device mismatches (the same checks as DenseBundleAdjust, plus the priors and parameters).
absl::Status JointDepthScaleAdjust(const DenseBaProblem& problem, const JdsaPriors& priors,
                                   const DenseBaOptions& ba_options, const JdsaOptions& options,
                                   JdsaState* state, JdsaSummary* summary = nullptr);

// The prior as the JDSA aligns it: s_i(p) * prior_i(p) + o_i, [N, h, w] (invalid pixels: 0). parameters as
// in JdsaState; scale_grid_size is inferred from their width.
torch::Tensor AlignedPriorInverseDepths(const torch::Tensor& prior_inverse_depths,
                                        const torch::Tensor& parameters);

}  // namespace hislam
