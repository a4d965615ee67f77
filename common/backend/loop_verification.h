// Verifying loop candidates with the dense matcher (paper Sec. III-B): a candidate pair from
// FindLoopCandidates is only a guess from the current poses and depths; the matcher is run on it in both
// directions, around the current reprojection, and the pair is kept only when the match is good in both:
// the mean per-coordinate confidence over the source's pixels is at least min_mean_weight. The weight-free
// matcher's confidence already folds in distinctiveness, photometric error and forward-backward
// consistency, so a pair whose images do not show the same place gets low weights almost everywhere.
// Accepted pairs come with their targets and weights: they are the loop edges (both directions) of the PGBA.
#pragma once

#include <torch/types.h>

#include <vector>

#include "absl/status/statusor.h"
#include "common/backend/loop_detection.h"
#include "common/tracking/dense_matcher.h"

namespace hislam {

struct LoopVerificationOptions {
  // Mean confidence (weights in [0, 1], over all pixels and both coordinates) each direction needs. 0.25,
  // between what LoopVerificationTest measures on a generated room (256x192): a revisit one lap later 0.40
  // both ways, a pair whose images show another place 0.10 / 0.04. Not yet tuned on real sequences.
  double min_mean_weight = 0.25;

  absl::Status Validate() const;
};

struct VerifiedLoop {
  LoopCandidate candidate;
  double forward_mean_weight = 0.0;   // edge query -> match
  double backward_mean_weight = 0.0;  // edge match -> query
  bool accepted = false;
  MatchResult forward, backward;  // the matcher's targets and weights of both edges
};

// camera_from_world [N, 7], inverse_depths [N, h, w], intrinsics8 [4] of the 1/8 grid; features[k] the
// matcher's features of keyframe k. One Match call over both directions of every candidate. Returns one
// entry per candidate, in order. InvalidArgument for bad options or indices; matcher errors are passed on.
absl::StatusOr<std::vector<VerifiedLoop>> VerifyLoopCandidates(
    DenseMatcher& matcher, const std::vector<const FrameFeatures*>& features,
    const torch::Tensor& camera_from_world, const torch::Tensor& inverse_depths,
    const torch::Tensor& intrinsics8, const std::vector<LoopCandidate>& candidates,
    const LoopVerificationOptions& options = {});

}  // namespace hislam
