// Loop-closure candidates (paper Sec. III-B): for a new keyframe, the older keyframes that probably show
// the same place. A pair (query, j) is a candidate when all three of the paper's criteria hold:
//   - index gap: query - j >= min_index_gap (tau_temp; recent keyframes are the frontend's business),
//   - orientation: the angle between the two cameras' rotations (current estimates) is below
//     max_rotation_deg (tau_ori; cameras facing away from each other cannot share a view),
//   - flow distance: DROID's induced-flow frame distance (frame_distance.h, symmetric, current poses and
//     depths) is below max_flow_distance (tau_flow, 1/8-resolution pixels): the views overlap.
// Candidates are taken by increasing flow distance with non-maximum suppression (a chosen j suppresses
// j +- suppression_radius), at most max_candidates per query, and only once the buffer holds at least
// min_keyframes keyframes. Verifying a candidate with the matcher, and the edges it adds, come after this.
//
// Defaults: flow 22, rotation 120 degrees and 10 candidates from HI-SLAM2's code (../shared/notes/
// reference.md); its gap of 50 keyframes and search after 60 are for ScanNet-size sequences with hundreds of
// keyframes. Here the gap is the frontend's sliding window (25): pairs closer than that are the frontend's
// own proximity edges. Measured on generated rooms at 320x240 (deploy/config/demo_cpu.yaml, window 10): a lap
// has about 17 keyframes after redundancy removal, so 50 / 60 never found the first revisit (no loop in a
// two-lap run); demo_cpu.yaml sets 12 / 15 for its window of 10.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/tracking/frame_distance.h"

namespace hislam {

struct LoopDetectionOptions {
  double max_flow_distance = 22.0;  // tau_flow, 1/8-resolution pixels; > 0
  double max_rotation_deg = 120.0;  // tau_ori, degrees; in (0, 180]
  int64_t min_index_gap = 25;       // tau_temp, keyframes; >= 1
  int64_t min_keyframes = 30;       // no search before the buffer holds this many; >= 0
  int64_t max_candidates = 10;      // per query keyframe; >= 1
  int64_t suppression_radius = 2;   // a chosen candidate suppresses its neighbours within this; >= 0
  FrameDistanceOptions distance;    // symmetric by default, as DROID's loop search

  absl::Status Validate() const;
};

struct LoopCandidate {
  int64_t query = 0;  // keyframe indices into the buffer
  int64_t match = 0;  // older, query - match >= min_index_gap
  double flow_distance = 0.0;
  double rotation_deg = 0.0;
};

// camera_from_world [N, 7], inverse_depths [N, h, w] and intrinsics [N, 4] of the depth grid (a keyframe
// buffer's camera_from_world(), inverse_depths(), DepthIntrinsics()); query in [0, N). Returns the candidates
// of `query` sorted by flow distance (empty when none pass or N < min_keyframes). InvalidArgument for bad
// options, shapes or index.
absl::StatusOr<std::vector<LoopCandidate>> FindLoopCandidates(const torch::Tensor& camera_from_world,
                                                              const torch::Tensor& inverse_depths,
                                                              const torch::Tensor& intrinsics, int64_t query,
                                                              const LoopDetectionOptions& options = {});

}  // namespace hislam
