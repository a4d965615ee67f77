// CUDA fast paths of the dense BA's linearisation (Linearize in dense_ba.cc, the reference): reprojection
// through T_ji, residual, IRLS weight and the Jacobians w.r.t. both poses and the source inverse depth, one
// thread per (edge, pixel). The tensor code takes about eighty small ops for this, which on a GPU are bound
// by launch overhead; here it is one launch. Same formulas in the same order (DROID's projective transform
// with the paper's Eq. (1) reprojection). The edge reduction that follows it (ReduceEdges) is a second
// kernel.
#include <cuda_runtime.h>

#include "common/tracking/dense_ba_kernels_math.h"

namespace hislam {
namespace dense_ba_kernels {
namespace {

constexpr int kThreads = 128;

__global__ void LinearizeKernel(LinearizeArgs a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.edges * a.height * a.width) LinearizeOne(a, index);
}

__global__ void ReprojectKernel(ReprojectArgs a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.edges * a.height * a.width) ReprojectOne(a, index);
}

// Edge reduction: one block per edge. Each thread sums its pixels (a stride of kReductionThreads), the warps
// reduce by shuffles and the block through shared memory; no atomics, so no zeroed output is needed.
constexpr int kReductionThreads = 256;

__global__ void __launch_bounds__(kReductionThreads) EdgeReductionKernel(EdgeReductionArgs a) {
  const int64_t edge = blockIdx.x;
  float sums[kEdgeSums];
#pragma unroll
  for (int k = 0; k < kEdgeSums; ++k) sums[k] = 0.0f;
  for (int64_t pixel = threadIdx.x; pixel < a.pixels; pixel += kReductionThreads) {
    AccumulateEdgePixel(a, edge * a.pixels + pixel, sums);
  }
  constexpr int kWarps = kReductionThreads / 32;
  __shared__ float partial[kWarps][kEdgeSums];
  const int lane = threadIdx.x % 32, warp = threadIdx.x / 32;
#pragma unroll
  for (int k = 0; k < kEdgeSums; ++k) {
    float value = sums[k];
#pragma unroll
    for (int offset = 16; offset > 0; offset /= 2) value += __shfl_down_sync(0xffffffffu, value, offset);
    if (lane == 0) partial[warp][k] = value;
  }
  __syncthreads();
  for (int k = threadIdx.x; k < kEdgeSums; k += kReductionThreads) {
    float value = 0.0f;
    for (int w = 0; w < kWarps; ++w) value += partial[w][k];
    WriteEdgeSum(a, edge, k, value);
  }
}

}  // namespace

// One thread per (edge, pixel) of args.
template <typename Args>
std::string LaunchPerPixel(void (*kernel)(Args), const Args& args, void* stream) {
  const int64_t work = args.edges * args.height * args.width;
  if (work == 0) return {};
  const int blocks = static_cast<int>((work + kThreads - 1) / kThreads);
  kernel<<<blocks, kThreads, 0, static_cast<cudaStream_t>(stream)>>>(args);
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

std::string LaunchReproject(const ReprojectArgs& args, void* stream) {
  return LaunchPerPixel(ReprojectKernel, args, stream);
}

std::string LaunchLinearize(const LinearizeArgs& args, void* stream) {
  return LaunchPerPixel(LinearizeKernel, args, stream);
}

std::string LaunchEdgeReduction(const EdgeReductionArgs& args, void* stream) {
  if (args.edges == 0) return {};
  EdgeReductionKernel<<<static_cast<unsigned>(args.edges), kReductionThreads, 0,
                        static_cast<cudaStream_t>(stream)>>>(args);
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace dense_ba_kernels
}  // namespace hislam
