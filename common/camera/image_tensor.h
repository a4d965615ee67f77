// Host images as torch tensors, the one conversion every tensor module uses (tracking, mapping, benches).
#pragma once

#include <torch/types.h>

#include "common/core/image.h"

namespace hislam {

// [3, H, W] uint8 RGB on `device`; owns its memory (the image may go away afterwards).
torch::Tensor RgbImageToTensor(const RgbImage& image, torch::Device device = torch::kCPU);

// [H, W] float32 metres on `device` (0 stays the invalid marker); owns its memory.
torch::Tensor DepthImageToTensor(const DepthImage& depth, torch::Device device = torch::kCPU);

}  // namespace hislam
