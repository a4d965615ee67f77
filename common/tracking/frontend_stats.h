// The frontend's counters and stage times (Frontend::stats()), in a header of their own without torch types
// so that the torch-free session interface (common/pipeline/tracker_session.h) can hand them on.
#pragma once

#include <cstdint>
#include <string>

namespace hislam {

// Wall-clock time per stage, accumulated over all Track() calls (milliseconds).
struct FrontendStats {
  int64_t frames = 0;
  int64_t keyframes_added = 0;
  int64_t keyframes_removed = 0;
  int64_t matched_edges = 0;      // edges matched in total (one match = one edge)
  double motion_filter_ms = 0.0;  // motion filter: ComputeFeatures + its match to the last keyframe
  double matcher_ms = 0.0;        // Match of the pose-only rematches and the update loop
  double ba_ms = 0.0;             // DenseBundleAdjust and PoseOnlyBundleAdjust
  double total_ms = 0.0;          // whole Track() calls
  // The warm-up's two-view start: whether it was used; the pair it used, or why it was not used.
  bool two_view_init_used = false;
  std::string two_view_init_message;
  // Monocular priors: keyframes that got a depth / normal prior, JDSA calls and their time, and the prior
  // source's failures (the keyframe is then kept without priors) with the last message.
  int64_t keyframes_with_depth_prior = 0;
  int64_t keyframes_with_normal_prior = 0;
  int64_t jdsa_calls = 0;
  double jdsa_ms = 0.0;
  int64_t prior_failures = 0;
  std::string last_prior_error;
};

}  // namespace hislam
