// What the backend publishes after a global optimisation (loop-closure PGBA, HI-SLAM Sec. III-C): new poses
// and per-keyframe depth scales, so that the mapper can move its keyframes instead of re-reading them.
// Plain data and its construction from Sim(3) poses (no torch, no protobuf).
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"

namespace hislam {

// PGBA optimises Sim(3) poses; afterwards each pose goes back to SE(3) and the keyframe's depth absorbs the
// scale (as HI-SLAM2 does). The correction is therefore carried as the new absolute pose plus that depth
// scale rather than as a Sim(3) delta: the absolute pose stays right even when a consumer has missed
// intermediate pose refinements, and only the scale is relative (to previous_version below).
struct KeyframeCorrection {
  int64_t keyframe_id = 0;
  Se3d world_from_camera;  // the keyframe's pose after the update (replaces the old pose)
  // Depth of this keyframe after / before the update, > 0: depth_new = depth_scale * depth_old, i.e.
  // inverse_depth_new = inverse_depth_old / depth_scale. 1 when only the pose moved.
  double depth_scale = 1.0;
};

struct GlobalUpdate {
  int64_t version = 0;           // map version this update produces; versions increase
  int64_t previous_version = 0;  // version the depth scales are relative to; < version
  // At most one entry per keyframe id; keyframes not listed are unchanged. A consumer whose state is not at
  // previous_version cannot apply the scales and must re-read the keyframes instead.
  std::vector<KeyframeCorrection> corrections;
};

// The update a Sim(3) optimisation publishes: each keyframe's optimised world_from_camera (s R, t) becomes
// the rigid pose (R, t) with depth_scale s. Why: a camera-frame point x of the old depths maps to the world
// point s R x + t; with the rigid pose the same world point needs the camera-frame point s x, i.e. depths
// times s (inverse depths divided by s). ids and world_from_camera pair up (same length, unique ids, finite
// poses with positive scale); InvalidArgument otherwise. version must exceed previous_version.
absl::StatusOr<GlobalUpdate> MakeGlobalUpdate(const std::vector<int64_t>& keyframe_ids,
                                              const std::vector<Sim3d>& world_from_camera,
                                              int64_t previous_version, int64_t version);

}  // namespace hislam
