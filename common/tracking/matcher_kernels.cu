// CUDA fast path of the correlation matcher's per-point loops (CorrelationMatcher's Search levels and its
// Lucas-Kanade refinement). The tensor code in correlation_matcher.cc is the reference: these kernels
// compute the same formulas in the same order, one thread per (edge, point), so that a search level is one
// launch instead of about forty small tensor ops and the whole three-stage refinement one launch instead of
// about three hundred (on a GPU those ops are bound by launch overhead, not arithmetic).
#include <cuda_runtime.h>

#include "common/tracking/matcher_kernels_math.h"

namespace hislam {
namespace matcher_kernels {
namespace {

constexpr int kThreads = 128;

int Blocks(int64_t work) { return static_cast<int>((work + kThreads - 1) / kThreads); }

std::string LastError() {
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

__global__ void SearchLevelKernel(SearchLevelArgs a) {
  const int64_t i = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < a.edges * a.points) SearchLevelOne(a, i);
}

template <int kMaxSamples>
__global__ void RefineKernel(RefineArgs a) {
  const int64_t i = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < a.edges * a.points) RefineOne<kMaxSamples>(a, i);
}

}  // namespace

std::string LaunchSearchLevel(const SearchLevelArgs& args, void* stream) {
  if (args.radius < 1 || args.radius > kMaxSearchRadius) return "search radius outside [1, kMaxSearchRadius]";
  const int64_t work = args.edges * args.points;
  if (work == 0) return {};
  SearchLevelKernel<<<Blocks(work), kThreads, 0, static_cast<cudaStream_t>(stream)>>>(args);
  return LastError();
}

std::string LaunchRefine(const RefineArgs& args, void* stream) {
  if (args.stages < 1 || args.stages > kMaxRefineStages) return "refine stages outside [1, kMaxRefineStages]";
  if (args.patch_size < 1 || args.patch_size > kMaxPatchSize) return "patch size outside [1, kMaxPatchSize]";
  const int64_t work = args.edges * args.points;
  if (work == 0) return {};
  const cudaStream_t s = static_cast<cudaStream_t>(stream);
  if (args.patch_size <= 8) {
    RefineKernel<64><<<Blocks(work), kThreads, 0, s>>>(args);
  } else {
    RefineKernel<kMaxPatchSize * kMaxPatchSize><<<Blocks(work), kThreads, 0, s>>>(args);
  }
  return LastError();
}

}  // namespace matcher_kernels
}  // namespace hislam
