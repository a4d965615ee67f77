// Torch face of the correlation matcher's fused per-point arithmetic (matcher_kernels_math.h): the whole
// match of a chunk of edges after the global shift, for float32 tensors, as one CUDA kernel
// (matcher_kernels.cu) on CUDA tensors and as a host loop over the same arithmetic on CPU tensors. The
// matcher uses it on CUDA (FusedMatcherApplies); the host loop exists so that the CPU tests check the
// kernel's arithmetic against the tensor code, which stays the matcher's CPU path and reference. Builds
// without HISLAM_WITH_CUDA have no kernel: MatcherKernelsBuilt() is false and CUDA tensors are refused.
#pragma once

#include <torch/types.h>

#include <vector>

#include "common/tracking/correlation_matcher.h"

namespace hislam {

// Whether this build contains the CUDA kernel.
bool MatcherKernelsBuilt();

// Whether the fused arithmetic can take these tensors and options: float32, search radius, pyramid levels,
// stages and patch size within its fixed limits, and on a CUDA device in a build with the kernel, or on the
// CPU when `on_cpu` is set.
bool FusedMatcherApplies(const torch::Tensor& example, int search_radius, int refine_stages, int patch_size,
                         bool on_cpu = false, int pyramid_levels = 1);

struct FusedMatchOutput {
  torch::Tensor targets;  // [E,N,2] 1/8 coordinates in the destinations
  torch::Tensor weights;  // [E,N,2]
};

// The match of E edges over the 1/8 grid of grid_height x grid_width points (N): descriptor pyramids per
// level [E,K,h_l,w_l] of the sources and destinations, refinement images per stage [E,3,H_s,W_s], the
// current reprojections `start` [E,N,2] and the global shift [E,1,2] (undefined: none). The options' search,
// refinement, weight and forward-backward settings apply. Throws c10::Error on bad shapes or a CUDA failure
// (the matcher turns it into a status).
FusedMatchOutput FusedMatch(const std::vector<torch::Tensor>& source_descriptors,
                            const std::vector<torch::Tensor>& destination_descriptors,
                            const std::vector<torch::Tensor>& source_images,
                            const std::vector<torch::Tensor>& destination_images, const torch::Tensor& start,
                            const torch::Tensor& shift, int grid_height, int grid_width,
                            const CorrelationMatcherOptions& options);

// Whether FusedGlobalShift takes a shift level of this size with this radius (the kernel keeps the level's
// search starts and the shifts' scores in shared memory).
bool FusedGlobalShiftApplies(int64_t level_height, int64_t level_width, int radius);

// The whole-image shift of the search start per edge (correlation_matcher.cc's GlobalShift): descriptors at
// the shift level [E,K,h_l,w_l] of the sources and destinations, the 1/8 start [E,h,w,2]. Returns [E,1,2]
// (1/8 pixels). Throws c10::Error on bad shapes or a CUDA failure.
torch::Tensor FusedGlobalShift(const torch::Tensor& source, const torch::Tensor& destination,
                               const torch::Tensor& start, int level,
                               const CorrelationMatcherOptions& options);

}  // namespace hislam
