// CUDA fast path of RenderRays + ComputeMappingLosses (volume_rendering.cc and mapping_losses.cc are the
// reference): one thread per ray, two passes (count, then gradients). Through autograd the rendering, the
// five losses and their backward are about two hundred small kernels per mapping iteration.
#include <cuda_runtime.h>

#include "common/mapping/rendering_loss_kernels_math.h"

namespace hislam {
namespace rendering_loss_kernels {
namespace {

// Small blocks: a mapping batch is only 2048 rays (threads), and 64-thread blocks left most SMs idle.
constexpr int kThreads = 16;

template <Pass kPass>
__global__ void RayKernel(Args a) {
  const int64_t r = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (r < a.rays) RayOne(a, r, kPass);
}

}  // namespace

std::string LaunchPass(Pass pass, const Args& args, void* stream) {
  if (args.rays == 0) return {};
  const int blocks = static_cast<int>((args.rays + kThreads - 1) / kThreads);
  const cudaStream_t cuda_stream = static_cast<cudaStream_t>(stream);
  if (pass == Pass::kCount) {
    RayKernel<Pass::kCount><<<blocks, kThreads, 0, cuda_stream>>>(args);
  } else {
    RayKernel<Pass::kGradient><<<blocks, kThreads, 0, cuda_stream>>>(args);
  }
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace rendering_loss_kernels
}  // namespace hislam
