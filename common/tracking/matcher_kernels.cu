// CUDA fast path of the correlation matcher (CorrelationMatcher::Match after the global shift). The tensor
// code in correlation_matcher.cc is the reference: this kernel computes the same formulas in the same order
// (matcher_kernels_math.h), one thread per (edge, point), so that a chunk of edges is one launch instead of
// several hundred small tensor ops (on a GPU those are bound by launch overhead, not arithmetic), and the
// search correlates only the window it reads instead of building the all-pairs correlation volume (about
// 40 MB per edge at 384 x 512, which bounded how many edges could be matched together).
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

template <int kMaxSamples, int kRadius>
__global__ void MatchKernel(MatchArgs a) {
  const int64_t i = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < a.edges * a.grid_height * a.grid_width) MatchOne<kMaxSamples, kRadius>(a, i);
}

template <int kMaxSamples>
void LaunchMatchWithSamples(const MatchArgs& a, int64_t work, cudaStream_t s) {
  static_assert(kMaxSearchRadius == 4, "one instantiation per radius below");
  switch (a.radius) {
    case 1:
      MatchKernel<kMaxSamples, 1><<<Blocks(work), kThreads, 0, s>>>(a);
      break;
    case 2:
      MatchKernel<kMaxSamples, 2><<<Blocks(work), kThreads, 0, s>>>(a);
      break;
    case 3:
      MatchKernel<kMaxSamples, 3><<<Blocks(work), kThreads, 0, s>>>(a);
      break;
    default:
      MatchKernel<kMaxSamples, 4><<<Blocks(work), kThreads, 0, s>>>(a);
      break;
  }
}

// One block per edge: the block's threads share the level pixels' centres, then the shifts' scores.
__global__ void GlobalShiftKernel(GlobalShiftArgs a) {
  extern __shared__ float shared[];
  const int points = a.level_height * a.level_width, side = 2 * a.radius + 1;
  float* centres = shared;
  float* scores = shared + 2 * points;
  const int64_t edge = blockIdx.x;
  for (int q = threadIdx.x; q < points; q += blockDim.x) GlobalShiftCentre(a, edge, q, centres + 2 * q);
  __syncthreads();
  for (int t = threadIdx.x; t < side * side; t += blockDim.x)
    scores[t] = GlobalShiftScore(a, edge, t, centres);
  __syncthreads();
  if (threadIdx.x == 0) GlobalShiftChoose(a, edge, scores);
}

}  // namespace

std::string LaunchMatch(const MatchArgs& args, void* stream) {
  if (args.radius < 1 || args.radius > kMaxSearchRadius) return "search radius outside [1, kMaxSearchRadius]";
  if (args.levels < 1 || args.levels > kMaxLevels) return "pyramid levels outside [1, kMaxLevels]";
  if (args.stages < 1 || args.stages > kMaxRefineStages) return "refine stages outside [1, kMaxRefineStages]";
  if (args.patch_size < 1 || args.patch_size > kMaxPatchSize) return "patch size outside [1, kMaxPatchSize]";
  const int64_t work = args.edges * args.grid_height * args.grid_width;
  if (work == 0) return {};
  const cudaStream_t s = static_cast<cudaStream_t>(stream);
  if (args.patch_size <= 8) {
    LaunchMatchWithSamples<64>(args, work, s);
  } else {
    LaunchMatchWithSamples<kMaxPatchSize * kMaxPatchSize>(args, work, s);
  }
  return LastError();
}

std::string LaunchGlobalShift(const GlobalShiftArgs& args, void* stream) {
  const int64_t shared = GlobalShiftSharedBytes(args);
  if (shared > kMaxGlobalShiftSharedBytes)
    return "global shift level too large for the kernel's shared memory";
  if (args.edges == 0) return {};
  GlobalShiftKernel<<<static_cast<unsigned>(args.edges), 256, static_cast<size_t>(shared),
                      static_cast<cudaStream_t>(stream)>>>(args);
  return LastError();
}

}  // namespace matcher_kernels
}  // namespace hislam
