// The motion filter of the frontend (HI-SLAM Sec. III-A, DROID-SLAM's MotionFilter): every incoming frame
// gets its matcher features once; its dense correspondences to the last keyframe, searched from the
// identity reprojection (the pixel grid, no pose or depth needed), give a confidence-weighted mean flow at
// 1/8 resolution. A frame whose mean flow exceeds the threshold is a keyframe candidate. Frames with no
// confident match (black, texture-less) have zero flow and are never candidates.
//
// The match result is kept in the returned check: the frontend reuses it as the first measurement of the
// frame's pose-only BA against the same keyframe, so each frame costs one match here.
#pragma once

#include <torch/types.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/tracking/dense_matcher.h"

namespace hislam {

struct MotionFilterOptions {
  // Mean flow (pixels at 1/8 resolution) to the last keyframe above which a frame is a keyframe candidate.
  // Default 2.4 (DROID; its TUM evaluation used 1.5).
  double flow_threshold = 2.4;
  // Weighted mean over pixels with total weight below this (sum of per-pixel confidences in [0, 1]) is
  // undefined: the flow is reported as 0 (no evidence of motion). Default 1.0 (one fully confident pixel).
  double min_total_weight = 1.0;

  absl::Status Validate() const;
};

struct MotionCheck {
  FrameFeatures features;  // the frame's matcher features (computed once)
  // The match of the last keyframe's 1/8 pixels into this frame (edge keyframe -> frame, from the pixel
  // grid): targets and weights [1, h, w, 2]. Undefined when there was no keyframe yet.
  MatchResult match;
  double mean_flow = 0.0;     // confidence-weighted mean flow magnitude, 1/8 pixels
  double total_weight = 0.0;  // sum over pixels of the mean of both coordinate weights
  bool is_candidate = false;  // mean_flow > flow_threshold, or no keyframe yet
};

class MotionFilter {
 public:
  // The matcher must outlive the filter.
  static absl::StatusOr<MotionFilter> Create(const MotionFilterOptions& options, DenseMatcher* matcher);

  // image: [3, H, W] uint8 RGB at tracking resolution. last_keyframe: features of the last keyframe, or
  // null for the first frame (which is then a candidate). previous: the match of the previous frame against
  // the same keyframe, or null; its confident targets (elsewhere its median flow) start the search instead of
  // the pixel grid, so that flow growing over the frames since the keyframe is followed rather than lost
  // (from the grid, pixels beyond about 2 px at 1/8 lose confidence and the mean flow saturates).
  // InvalidArgument for bad images or features.
  absl::StatusOr<MotionCheck> Check(const torch::Tensor& image, const FrameFeatures* last_keyframe,
                                    const MatchResult* previous = nullptr) const;

  const MotionFilterOptions& options() const { return options_; }

 private:
  MotionFilter(const MotionFilterOptions& options, DenseMatcher* matcher)
      : options_(options), matcher_(matcher) {}

  MotionFilterOptions options_;
  DenseMatcher* matcher_ = nullptr;
};

}  // namespace hislam
