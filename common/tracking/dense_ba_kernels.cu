// CUDA fast path of the dense BA's linearisation (Linearize in dense_ba.cc, the reference): reprojection
// through T_ji, residual, IRLS weight and the Jacobians w.r.t. both poses and the source inverse depth, one
// thread per (edge, pixel). The tensor code takes about eighty small ops for this, which on a GPU are bound
// by launch overhead; here it is one launch. Same formulas in the same order (DROID's projective transform
// with the paper's Eq. (1) reprojection).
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

}  // namespace dense_ba_kernels
}  // namespace hislam
