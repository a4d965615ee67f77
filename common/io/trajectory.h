// A timestamped camera trajectory (world-from-camera poses).
#pragma once

#include <cstdint>
#include <vector>

#include "common/geometry/se3.h"

namespace hislam {

struct StampedPose {
  int64_t timestamp_ns = 0;
  Se3d world_from_camera;
};

using Trajectory = std::vector<StampedPose>;

}  // namespace hislam
