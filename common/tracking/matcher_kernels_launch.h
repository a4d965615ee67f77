// Plain-C++ interface of the correlation matcher's CUDA kernels (matcher_kernels.cu). It holds no torch and
// no CUDA types, so the kernels compile with nvcc alone and the torch glue (matcher_kernels.cc) only passes
// raw device pointers. All arrays are contiguous float32 on the device; "stream" is a cudaStream_t.
#pragma once

#include <cstdint>
#include <string>

namespace hislam {
namespace matcher_kernels {

inline constexpr int kMaxRefineStages = 3;
inline constexpr int kMaxPatchSize = 16;
inline constexpr int kMaxSearchRadius = 4;

// One coarse-to-fine search level for every (edge, point): the correlation window around `centre` read
// from the level's correlation volume with bilinear weights, minus the motion prior, argmax, parabola
// sub-pixel offset, and the centre moved by the step (CorrelationMatcher's Search, one level).
struct SearchLevelArgs {
  const float* volume = nullptr;  // [E, N, level_height * level_width]
  const float* centre = nullptr;  // [E, N, 2] 1/8 coordinates: the search centre at this level
  const float* start = nullptr;   // [E, N, 2] 1/8 coordinates: the motion prior's origin
  float* next_centre = nullptr;   // [E, N, 2] out: centre + 2^level * step
  float* distinct = nullptr;      // [E, N] out (may be null): best minus second-best correlation
  int64_t edges = 0, points = 0;
  int level = 0;
  int level_height = 0, level_width = 0;
  int radius = 3;
  float prior_coefficient = 0.0f;  // motion_prior_weight / motion_prior_scale^2
};

// Translation-only inverse-compositional Lucas-Kanade over all stages for every (edge, point)
// (CorrelationMatcher's Refine).
struct RefineArgs {
  const float* templ[kMaxRefineStages] = {};   // per stage [E, 3, H_s, W_s] (gray, gx, gy)
  const float* target[kMaxRefineStages] = {};  // per stage [E, 3, H_s, W_s]
  int stage_height[kMaxRefineStages] = {};
  int stage_width[kMaxRefineStages] = {};
  int stages = 1;                       // stages run: stages - 1 (coarsest) .. 0
  const float* templ_points = nullptr;  // [E, N, 2] full-resolution coordinates in the template image
  const float* initial = nullptr;       // [E, N, 2] full-resolution start in the target image
  float* position = nullptr;            // [E, N, 2] out
  float* ncc = nullptr;                 // [E, N] out: ZNCC of the final full-resolution patches
  float* texture = nullptr;             // [E, N, 2] out: RMS template gradient (x, y)
  int64_t edges = 0, points = 0;
  int patch_size = 8;
  int iterations = 4;
  float max_step = 2.0f;
};

// Launch on the stream; an empty string on success, else CUDA's error message.
std::string LaunchSearchLevel(const SearchLevelArgs& args, void* stream);
std::string LaunchRefine(const RefineArgs& args, void* stream);

}  // namespace matcher_kernels
}  // namespace hislam
