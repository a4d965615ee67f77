// CUDA fast path of the hash-grid encoding (HashGridEncode in hash_grid.cc, the reference): one thread per
// (point, level) finds the cell, its 8 corner rows and trilinear weights and interpolates the features; the
// backward kernels scatter into the table and form the point gradient and its own derivative (the normal
// loss differentiates the SDF gradient again). The tensor code materialises [8, N, L] int64 index and weight
// tensors through some sixty ops per call; here each pass is one launch reading the table rows it needs.
#include <cuda_runtime.h>

#include "common/mapping/hash_grid_kernels_math.h"

namespace hislam {
namespace hash_grid_kernels {
namespace {

constexpr int kThreads = 256;

template <Pass kPass>
__global__ void PassKernel(Args a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.points * a.levels.count) RunOne<kPass>(a, index);
}

}  // namespace

std::string LaunchPass(Pass pass, const Args& args, void* stream) {
  const int64_t work = args.points * args.levels.count;
  if (work == 0) return {};
  const int blocks = static_cast<int>((work + kThreads - 1) / kThreads);
  const cudaStream_t cuda_stream = static_cast<cudaStream_t>(stream);
  switch (pass) {
    case Pass::kEncode:
      PassKernel<Pass::kEncode><<<blocks, kThreads, 0, cuda_stream>>>(args);
      break;
    case Pass::kTableGradient:
      PassKernel<Pass::kTableGradient><<<blocks, kThreads, 0, cuda_stream>>>(args);
      break;
    case Pass::kPointGradient:
      PassKernel<Pass::kPointGradient><<<blocks, kThreads, 0, cuda_stream>>>(args);
      break;
    case Pass::kPointGradientBackward:
      PassKernel<Pass::kPointGradientBackward><<<blocks, kThreads, 0, cuda_stream>>>(args);
      break;
    case Pass::kCombinedTableGradient:
      PassKernel<Pass::kCombinedTableGradient><<<blocks, kThreads, 0, cuda_stream>>>(args);
      break;
  }
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace hash_grid_kernels
}  // namespace hislam
