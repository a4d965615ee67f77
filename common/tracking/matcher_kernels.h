// Torch face of the correlation matcher's fused per-point arithmetic (matcher_kernels_math.h): one search
// level and the whole Lucas-Kanade refinement for float32 tensors, as CUDA kernels (matcher_kernels.cu) on
// CUDA tensors and as a host loop over the same arithmetic on CPU tensors. The matcher uses them on CUDA
// (FusedMatcherApplies); the host loop exists so that the CPU tests check the kernels' arithmetic against the
// tensor code, which stays the matcher's CPU path and reference. Builds without HISLAM_WITH_CUDA have no
// kernels: MatcherKernelsBuilt() is false and CUDA tensors are refused.
#pragma once

#include <torch/types.h>

#include <vector>

namespace hislam {

// Whether this build contains the CUDA kernels.
bool MatcherKernelsBuilt();

// Whether the fused arithmetic can take these tensors and options: float32, search radius, stages and patch
// size within its fixed limits, and on a CUDA device in a build with the kernels, or on the CPU when
// `on_cpu` is set.
bool FusedMatcherApplies(const torch::Tensor& example, int search_radius, int refine_stages, int patch_size,
                         bool on_cpu = false);

struct SearchLevelOutput {
  torch::Tensor next_centre;  // [E,N,2] 1/8 coordinates
  torch::Tensor distinct;     // [E,N] when requested, else undefined
};

// One level of the coarse-to-fine search: volume [E,N,hl*wl], centre and start [E,N,2]. Throws c10::Error
// on a CUDA failure (the matcher turns it into a status).
SearchLevelOutput FusedSearchLevel(const torch::Tensor& volume, const torch::Tensor& centre,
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
RefineOutput FusedRefine(const std::vector<torch::Tensor>& templ, const std::vector<torch::Tensor>& target,
                         const torch::Tensor& templ_points, const torch::Tensor& initial, int stages,
                         int patch_size, int iterations, double max_step);

}  // namespace hislam
