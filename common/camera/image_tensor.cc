#include "common/camera/image_tensor.h"

#include <cstdint>

namespace hislam {

torch::Tensor RgbImageToTensor(const RgbImage& image, torch::Device device) {
  // from_blob does not own the pixels: the contiguous permuted copy (and clone on the CPU) does.
  const torch::Tensor hwc = torch::from_blob(const_cast<uint8_t*>(image.pixels.data()),
                                             {image.height, image.width, 3}, torch::kUInt8);
  // Non-blocking: the frame need not wait for the GPU work queued before it (pageable memory is staged at
  // once).
  return hwc.permute({2, 0, 1}).contiguous().to(device, /*non_blocking=*/true).clone();
}

torch::Tensor DepthImageToTensor(const DepthImage& depth, torch::Device device) {
  return torch::from_blob(const_cast<float*>(depth.meters.data()), {depth.height, depth.width},
                          torch::kFloat32)
      .to(device)
      .clone();
}

}  // namespace hislam
