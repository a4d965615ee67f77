// The depth rows of HI-SLAM's ablation table (Tab. V: aligned prior, BA only, BA + JDSA), for hislam_run
// and the tests: keyframe depths of a Frontend against the dataset's ground-truth depth, in metres after the
// Sim(3) alignment of the keyframe trajectory to the ground truth (the monocular map has no metric scale).
//
// Each keyframe's 1/8-grid pixel (x, y) sits at image position (8 x + 3.5, 8 y + 3.5) (DROID's grid), so
// its ground truth is the mean of the four valid full-resolution depths nearest that centre; pixels without
// valid ground truth are skipped. The BA depth is 1 / inverse_depth; the aligned prior is
// 1 / (s_i prior + o_i) with the JDSA's final parameters (keyframes whose parameters were never estimated
// are skipped for that row). Estimated depths are clamped to 10 m (see the .cc) so that a few unconstrained
// pixels at the BA's minimum inverse depth do not decide the mean.
#pragma once

#include <cstdint>
#include <map>

#include "absl/status/statusor.h"
#include "common/core/image.h"
#include "common/io/trajectory.h"
#include "common/tracking/frontend.h"

namespace hislam {

struct KeyframeDepthEvaluation {
  int64_t keyframes = 0;         // keyframes with ground-truth depth
  double scale = 0.0;            // metres per map unit (Sim(3) alignment of the keyframe trajectory)
  double keyframe_ate_m = -1.0;  // ATE RMSE of the keyframe trajectory after that alignment
  double estimate_l1_m = -1.0;   // mean |depth - gt| of the tracker's keyframe depths (-1: none)
  int64_t estimate_pixels = 0;
  double aligned_prior_l1_m = -1.0;  // the same for the JDSA-aligned prior (-1: no estimated prior)
  int64_t aligned_prior_pixels = 0;
  // The prior aligned to the ground truth itself (per keyframe least-squares scale and offset in inverse
  // depth): the best any alignment can do, for judging the JDSA's (-1: no prior).
  double oracle_prior_l1_m = -1.0;
};

// ground_truth_depth: tracking-resolution depth by frame timestamp (at least the keyframes'); ground_truth:
// the dataset's poses (for the alignment). FailedPrecondition when fewer than three keyframes have ground
// truth poses.
absl::StatusOr<KeyframeDepthEvaluation> EvaluateKeyframeDepths(
    const Frontend& frontend, const std::map<int64_t, DepthImage>& ground_truth_depth,
    const Trajectory& ground_truth);

}  // namespace hislam
