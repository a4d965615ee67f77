// One input frame as every dataset reader yields it.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "common/geometry/se3.h"
#include "common/core/image.h"

namespace hislam {

struct Frame {
  int64_t index = 0;         // position in the sequence, from 0
  int64_t timestamp_ns = 0;  // nanoseconds; dataset timestamps converted exactly where they are decimal
  RgbImage rgb;
  std::optional<DepthImage> depth;            // metric depth, when the dataset has it
  std::optional<Se3d> world_from_camera;      // ground truth, when the dataset has it
  std::string source;                         // file the image came from (for error messages)
};

}  // namespace hislam
