// Torch face of the correlation matcher's CUDA kernels (matcher_kernels.cu): one search level and the whole
// Lucas-Kanade refinement for float32 CUDA tensors. Builds without HISLAM_WITH_CUDA have no kernels:
// MatcherKernelsBuilt() is false there and the matcher keeps its tensor code, which is also the reference
// these kernels are tested against (tests/tracking/correlation_matcher_test.cc).
#pragma once

#include <torch/types.h>

#include <vector>

namespace hislam {

// Whether this build contains the kernels.
bool MatcherKernelsBuilt();

// Whether the kernels can take these tensors (float32, on a CUDA device) and options (radius and patch
// size within the kernels' fixed limits).
bool MatcherKernelsApply(const torch::Tensor& example, int search_radius, int refine_stages, int patch_size);

struct SearchLevelOutput {
  torch::Tensor next_centre;  // [E,N,2] 1/8 coordinates
  torch::Tensor distinct;     // [E,N] when requested, else undefined
};

// One level of the coarse-to-fine search: volume [E,N,hl*wl], centre and start [E,N,2]. Throws c10::Error
// on a CUDA failure (the matcher turns it into a status).
SearchLevelOutput SearchLevelOnCuda(const torch::Tensor& volume, const torch::Tensor& centre,
                                    const torch::Tensor& start, int level, int64_t level_height,
                                    int64_t level_width, int radius, double prior_coefficient,
                                    bool want_distinct);

struct RefineOutput {
  torch::Tensor position;  // [E,N,2] full-resolution coordinates in the target image
  torch::Tensor ncc;       // [E,N]
  torch::Tensor texture;   // [E,N,2]
};

// Lucas-Kanade over stages (stages - 1 .. 0) of templ/target [E,3,H_s,W_s] for template points and starts
// [E,N,2] (full resolution).
RefineOutput RefineOnCuda(const std::vector<torch::Tensor>& templ, const std::vector<torch::Tensor>& target,
                          const torch::Tensor& templ_points, const torch::Tensor& initial, int stages,
                          int patch_size, int iterations, double max_step);

}  // namespace hislam
