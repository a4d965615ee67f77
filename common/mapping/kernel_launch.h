// The torch side of launching the mapper's fused kernels (hash_grid_kernels, field_kernels,
// rendering_loss_kernels): each exposes a plain-C++ LaunchPass that takes a cudaStream_t as void*; this runs
// one on the current CUDA stream of a tensor's device (the mapper's own stream when the session set one),
// so that the kernels order with the tensor ops around them.
#pragma once

#include <torch/types.h>

#include <functional>
#include <string>

namespace hislam {

// Whether this build compiled the mapper's CUDA kernels (HISLAM_WITH_CUDA).
bool MappingKernelsBuilt();

// Calls launch(stream) on `like`'s device and current stream; launch returns CUDA's error message or an
// empty string. Throws c10::Error naming `caller` for a launch error or in a build without the kernels.
void LaunchOnCurrentStream(const torch::Tensor& like, const char* caller,
                           const std::function<std::string(void* stream)>& launch);

}  // namespace hislam
