#include "common/backend/global_update.h"

#include <set>

#include "absl/strings/str_format.h"

namespace hislam {

absl::StatusOr<GlobalUpdate> MakeGlobalUpdate(const std::vector<int64_t>& keyframe_ids,
                                              const std::vector<Sim3d>& world_from_camera,
                                              int64_t previous_version, int64_t version) {
  if (keyframe_ids.size() != world_from_camera.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("MakeGlobalUpdate: %d ids for %d poses",
                                                      keyframe_ids.size(), world_from_camera.size()));
  }
  if (version <= previous_version) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "MakeGlobalUpdate: version %d must exceed previous_version %d", version, previous_version));
  }
  GlobalUpdate update;
  update.version = version;
  update.previous_version = previous_version;
  std::set<int64_t> seen;
  for (size_t k = 0; k < keyframe_ids.size(); ++k) {
    const Sim3d& pose = world_from_camera[k];
    if (!seen.insert(keyframe_ids[k]).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("MakeGlobalUpdate: keyframe id %d twice", keyframe_ids[k]));
    }
    if (!pose.IsValid()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "MakeGlobalUpdate: pose of keyframe %d is not finite with positive scale", keyframe_ids[k]));
    }
    update.corrections.push_back({keyframe_ids[k], pose.ToSe3(), pose.scale()});
  }
  return update;
}

}  // namespace hislam
