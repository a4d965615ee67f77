// Ground truth for tests of the 1/8-resolution tracking state on generated sequences.
#pragma once

#include <torch/types.h>

#include <cstdint>

#include "common/synth/sequence.h"

namespace hislam::testing {

// Inverse depth [h, w] (float64) of the camera at world_from_camera on the 1/8 grid of the sequence's
// images: the ray through each 1/8 pixel's full-resolution centre (8 x + 3.5) is cast into the scene; rays
// that hit nothing get miss_inverse_depth. The depth is the hit distance because the ray has z = 1.
inline torch::Tensor GroundTruthInverseDepth8(const SyntheticSequence& sequence,
                                              const Se3d& world_from_camera, int64_t h, int64_t w,
                                              double miss_inverse_depth = 0.1) {
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  torch::Tensor disps = torch::empty({h, w}, torch::kFloat64);
  auto disp = disps.accessor<double, 2>();
  for (int64_t y = 0; y < h; ++y) {
    for (int64_t x = 0; x < w; ++x) {
      const Eigen::Vector3d ray((8.0 * x + 3.5 - k.cx) / k.fx, (8.0 * y + 3.5 - k.cy) / k.fy, 1.0);
      RayHit hit;
      const bool ok = sequence.raycaster().Intersect(world_from_camera.translation(),
                                                     world_from_camera.rotation() * ray, &hit);
      disp[y][x] = ok ? 1.0 / hit.t : miss_inverse_depth;
    }
  }
  return disps;
}

}  // namespace hislam::testing
