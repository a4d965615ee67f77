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

__global__ void EncodeKernel(Args a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.points * a.levels.count) EncodeOne(a, index);
}

__global__ void TableGradientKernel(Args a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.points * a.levels.count) TableGradientOne(a, index);
}

__global__ void PointGradientKernel(Args a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.points * a.levels.count) PointGradientOne(a, index);
}

__global__ void PointGradientBackwardKernel(Args a) {
  const int64_t index = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (index < a.points * a.levels.count) PointGradientBackwardOne(a, index);
}

template <typename Kernel>
std::string Launch(Kernel kernel, const Args& args, void* stream) {
  const int64_t work = args.points * args.levels.count;
  if (work == 0) return {};
  const int blocks = static_cast<int>((work + kThreads - 1) / kThreads);
  kernel<<<blocks, kThreads, 0, static_cast<cudaStream_t>(stream)>>>(args);
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace

std::string LaunchEncode(const Args& args, void* stream) { return Launch(EncodeKernel, args, stream); }
std::string LaunchTableGradient(const Args& args, void* stream) {
  return Launch(TableGradientKernel, args, stream);
}
std::string LaunchPointGradient(const Args& args, void* stream) {
  return Launch(PointGradientKernel, args, stream);
}
std::string LaunchPointGradientBackward(const Args& args, void* stream) {
  return Launch(PointGradientBackwardKernel, args, stream);
}

}  // namespace hash_grid_kernels
}  // namespace hislam
