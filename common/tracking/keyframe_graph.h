// The frontend's factor graph over keyframes (DROID-SLAM's factor graph, HI-SLAM Sec. III-A): directed
// edges (i, j) on which the matcher predicts dense correspondences and the dense BA (Eq. 1) minimises the
// reprojection error.
//
// Active edges are optimised by the frontend. Edges whose keyframes leave the sliding window (or that grow
// too old, or fall out under the factor cap) become INACTIVE: they keep their last targets and weights,
// because the loop-closure backend builds relative-pose factors from them (PGBA, Sec. III-C).
//
// Book-keeping (which edges exist) is on the host, as DROID does it between updates; targets and weights are
// device tensors [E, h, w, 2]. Indices are keyframe indices of the KeyframeBuffer; RemoveKeyframe() keeps
// them consistent with KeyframeBuffer::Remove().
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

struct KeyframeGraphOptions {
  // Keyframes within this index distance of a new keyframe are connected both ways. Default 2 (DROID).
  int64_t temporal_radius = 2;
  // Proximity candidates need a frame distance (frame_distance.h, pixels at 1/8 resolution) below this.
  // Default 16 (DROID; its TUM setting is 12).
  double proximity_threshold = 16.0;
  // Non-maximum suppression radius in (i, j) index space: a candidate (i, j) is dropped when an edge (a, b)
  // exists or was selected with |i - a| <= r and |j - b| <= r. Default 1 (DROID).
  int64_t nms_radius = 1;
  // Proximity candidates (i, j) need i - j <= this index gap; 0 = any gap. A frontend without a loop-closure
  // backend sets it below the loop detector's tau_temp so that it adds no edges across revisits. Default 0.
  int64_t max_proximity_index_gap = 0;
  // At most this many active (directed) edges; the oldest are made inactive beyond it. 0 = no cap.
  // Default 48 (DROID).
  int64_t max_factors = 48;
  // Sliding window of the frontend in keyframes; edges touching older keyframes are deactivated by
  // DeactivateOutsideWindow(). Default 25 (DROID).
  int64_t window_size = 25;
  // Storage of targets and weights.
  torch::Device device = torch::kCPU;
  torch::ScalarType dtype = torch::kFloat32;  // float32 or float64
  // Depth grid size (tracking resolution / 8); no default: must be set.
  int64_t depth_height = 0;
  int64_t depth_width = 0;

  absl::Status Validate() const;
};

// A set of directed edges with their measurements (row e of every member is edge e).
struct KeyframeEdges {
  std::vector<int64_t> ii;   // source keyframe index
  std::vector<int64_t> jj;   // target keyframe index
  std::vector<int64_t> age;  // number of UpdateMeasurements() calls since the edge was added
  torch::Tensor targets;     // [E, h, w, 2] (u, v) in j's 1/8 grid; zeros until measured
  torch::Tensor weights;     // [E, h, w, 2] in [0, 1]; zeros until measured

  int64_t size() const { return static_cast<int64_t>(ii.size()); }
};

// Edges of a window: indices into the active (or inactive) set and the matching subsets (new tensors).
struct KeyframeEdgeSelection {
  torch::Tensor indices;  // [K] int64, into the active (or inactive) edges
  torch::Tensor ii;       // [K] int64 on the graph's device
  torch::Tensor jj;       // [K] int64
  torch::Tensor targets;  // [K, h, w, 2]
  torch::Tensor weights;  // [K, h, w, 2]
};

class KeyframeGraph {
 public:
  static absl::StatusOr<KeyframeGraph> Create(const KeyframeGraphOptions& options);

  // Move-only: a copy would share the inactive storage.
  KeyframeGraph(KeyframeGraph&&) = default;
  KeyframeGraph& operator=(KeyframeGraph&&) = default;
  KeyframeGraph(const KeyframeGraph&) = delete;
  KeyframeGraph& operator=(const KeyframeGraph&) = delete;

  const KeyframeGraphOptions& options() const { return options_; }
  const KeyframeEdges& active() const { return active_; }
  const KeyframeEdges& inactive() const { return inactive_; }
  int64_t num_active() const { return active_.size(); }
  int64_t num_inactive() const { return inactive_.size(); }
  // Active ii / jj as int64 tensors [E] on the graph's device (new tensors).
  torch::Tensor ActiveIi() const;
  torch::Tensor ActiveJj() const;
  bool HasActiveEdge(int64_t i, int64_t j) const;

  // Adds the directed edges (ii[k], jj[k]) that are not active yet (self-edges are refused), with age 0 and
  // zero targets/weights. Returns how many were added. InvalidArgument for negative indices or a size
  // mismatch. Does not apply the factor cap (see EnforceMaxFactors()).
  absl::StatusOr<int64_t> AddEdges(const std::vector<int64_t>& ii, const std::vector<int64_t>& jj);

  // For a new keyframe k: edges (k, j) and (j, k) for max(0, k - temporal_radius) <= j < k.
  absl::StatusOr<int64_t> AddTemporalEdges(int64_t new_keyframe);

  // Proximity edges from a distance matrix: distance [Ni, Nj] (any device, floating; e.g. from
  // FrameDistanceMatrix) with entry (a, b) the distance between keyframes source_begin + a and
  // target_begin + b. Candidates are pairs with j < i - temporal_radius (older keyframes beyond the temporal
  // band) and a finite distance < proximity_threshold. In increasing distance, a candidate is taken unless
  // suppressed (nms_radius) by an active edge or an already taken one (either direction); each taken pair
  // adds (i, j) and (j, i); at most max_factors edges are added per call. Then EnforceMaxFactors() makes the
  // oldest active edges inactive. Returns the number of edges added.
  absl::StatusOr<int64_t> AddProximityEdges(int64_t source_begin, int64_t target_begin,
                                            const torch::Tensor& distance);

  // Makes the oldest active edges (largest age; ties: older keyframes, then earlier added) inactive until at
  // most max_factors remain. Returns how many were moved.
  int64_t EnforceMaxFactors();

  // Stores the frontend's latest targets and weights for all active edges ([E, h, w, 2] each, any device,
  // floating) and ages every active edge by one (DROID's age counts updates).
  absl::Status UpdateMeasurements(const torch::Tensor& targets, const torch::Tensor& weights);

  // Deactivates (moves to inactive, with their targets and weights) every active edge touching a keyframe
  // with index < first_keyframe. Returns how many were moved.
  int64_t DeactivateEdgesBefore(int64_t first_keyframe);
  // The sliding window for num_keyframes keyframes: DeactivateEdgesBefore(num_keyframes - window_size).
  int64_t DeactivateOutsideWindow(int64_t num_keyframes);
  // Deactivates active edges with age > max_age (DROID's frontend retires edges after 25 updates).
  int64_t DeactivateEdgesOlderThan(int64_t max_age);

  // Mirrors KeyframeBuffer::Remove(index): deletes every edge (active and inactive) touching the keyframe and
  // decrements indices above it. InvalidArgument for a negative index.
  absl::Status RemoveKeyframe(int64_t index);

  // Active edges with both ends in [begin, end).
  absl::StatusOr<KeyframeEdgeSelection> ActiveEdgesInWindow(int64_t begin, int64_t end) const;
  // Inactive edges with both ends in [begin, end): DROID's frontend adds those near the window to its BA as
  // factors with fixed targets and weights.
  absl::StatusOr<KeyframeEdgeSelection> InactiveEdgesInWindow(int64_t begin, int64_t end) const;

 private:
  KeyframeGraph() = default;
  // Moves active edges with keep[e] == false to the inactive set.
  int64_t Deactivate(const std::vector<bool>& keep);
  void AppendInactive(const KeyframeEdges& edges);
  absl::StatusOr<KeyframeEdgeSelection> EdgesInWindow(const KeyframeEdges& edges, int64_t begin,
                                                      int64_t end) const;

  KeyframeGraphOptions options_;
  KeyframeEdges active_;
  // inactive_.targets / weights are views [E, ...] of these [capacity, ...] tensors, which grow by doubling:
  // edges retire at every keyframe, and concatenating the whole set each time would be quadratic.
  KeyframeEdges inactive_;
  torch::Tensor inactive_targets_storage_;
  torch::Tensor inactive_weights_storage_;
  std::vector<int64_t> active_serial_;  // insertion order of active edges (tie-break in EnforceMaxFactors)
  int64_t next_serial_ = 0;
};

}  // namespace hislam
