// The dense matcher interface of the frontend (HI-SLAM Sec. III-A, DROID-SLAM's update step): for every
// directed edge (i, j) of the keyframe graph and every pixel p of keyframe i's 1/8-resolution grid, a target
// location in keyframe j and a per-coordinate confidence, given the bundle adjustment's current reprojection
// of p into j. The targets and weights are the measurements of the dense BA (paper Eq. 1).
//
// Two kinds of implementation fit this interface:
//  - weight-free (CorrelationMatcher, the default): stateless; searches a correlation pyramid around the
//    current reprojection and refines sub-pixel; AddEdges / RemoveEdges are no-ops and no damping is given.
//  - learned (DROID's update operator, later): keeps a per-edge hidden state ([E,128,h,w] GRU state
//    initialised from keyframe i's context features in AddEdges), looks up a correlation volume of 128-d
//    feature maps around the reprojection and outputs a flow delta (targets = coords + delta), weights and a
//    per-pixel damping (eta) for the depth block of the BA. It needs FrameFeatures::context and the previous
//    targets (MatchRequest::previous_targets) to form its motion features.
//
// Edge bookkeeping contract (used by the learned operator): the matcher's edge list is ordered; AddEdges
// appends, RemoveEdges deletes by mask, and MatchRequest's edges must equal that list in order. The
// weight-free matcher accepts any edges.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

// What a matcher caches per keyframe, computed once by DenseMatcher::ComputeFeatures. The tensors are opaque
// to callers (their layout belongs to the matcher that made them); they live on the image's device.
struct FrameFeatures {
  int image_height = 0;  // tracking resolution H x W (multiples of 8)
  int image_width = 0;
  // Correlation pyramid of descriptor maps at 1/8, 1/16, ... resolution (level l: [C, h / 2^l, w / 2^l]).
  // Learned operator: the 128-d feature map (DROID's fmap) and its pooled levels.
  std::vector<torch::Tensor> descriptor_pyramid;
  // Full-resolution images for sub-pixel refinement, coarse to fine stages (weight-free matcher only).
  std::vector<torch::Tensor> image_pyramid;
  // Learned operator only: context features (DROID's cnet output: GRU input and initial hidden state).
  torch::Tensor context;

  bool empty() const { return descriptor_pyramid.empty(); }
};

struct MatchRequest {
  torch::Tensor ii;  // [E] int64, source keyframe of each edge (index into the features table)
  torch::Tensor jj;  // [E] int64, target keyframe
  // [E,h,w,2] (u, v) in j's 1/8 image: the current reprojection Pi(T_ji * Pi^-1(p, d_i(p))) of each pixel p
  // of i. For a new edge with unknown depth the caller passes the identity-pose reprojection (the pixel
  // grid).
  torch::Tensor coords;
  // Optional [E,h,w,2]: the targets of the previous update of these edges (the learned operator's motion
  // features); undefined when there is none. The weight-free matcher ignores it.
  torch::Tensor previous_targets;
};

struct MatchResult {
  torch::Tensor targets;  // [E,h,w,2] (u, v) in j's 1/8 image, dtype and device of MatchRequest::coords
  torch::Tensor weights;  // [E,h,w,2] confidence per coordinate in [0, 1]; 0 = no measurement
  // Learned operator only: per-pixel damping for the depth block of the BA, [E,h,w] (DROID reduces it to
  // [N,h,w] per keyframe by averaging over the edges of i). Undefined tensor for the weight-free matcher.
  torch::Tensor damping;
};

class DenseMatcher {
 public:
  virtual ~DenseMatcher() = default;

  // A short name for logs ("correlation", "droid").
  virtual std::string Name() const = 0;

  // Per-keyframe features of an image [3,H,W] (uint8, or floating point in [0, 255]; RGB) with H and W
  // multiples of 8. The features live on the image's device. Errors on bad shapes or non-finite values.
  virtual absl::StatusOr<FrameFeatures> ComputeFeatures(const torch::Tensor& image) const = 0;

  // Targets and weights for the request's edges. `features[k]` are the features of keyframe index k (ii/jj
  // index this table; null entries are errors when referenced). All referenced features must have the same
  // image size, and coords must be [E,h,w,2] with h = H / 8, w = W / 8.
  virtual absl::StatusOr<MatchResult> Match(const MatchRequest& request,
                                            const std::vector<const FrameFeatures*>& features) = 0;

  // Per-edge state (learned operator): appends edges (ii, jj) [E'] int64, initialising their hidden state
  // from the features table. The weight-free matcher keeps nothing and returns OK.
  virtual absl::Status AddEdges(const torch::Tensor& ii, const torch::Tensor& jj,
                                const std::vector<const FrameFeatures*>& features) = 0;
  // Removes the edges where `remove` ([E] bool over the current edge list) is true.
  virtual absl::Status RemoveEdges(const torch::Tensor& remove) = 0;

  // True when MatchResult::damping is produced (learned operator).
  virtual bool ProducesDamping() const = 0;
};

}  // namespace hislam
