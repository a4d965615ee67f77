// Torch face of the hash-grid encoding's CUDA kernels (hash_grid_kernels.cu): a differentiable encoding with
// the layout of HashGridEncode ([N, L * F], level-major), whose gradient w.r.t. the points is itself
// differentiable (the normal loss of Eq. (5) differentiates the SDF gradient again). Builds without
// HISLAM_WITH_CUDA have no kernels; there the same arithmetic still runs through host loops on CPU tensors
// (HashGridOptions::fused_arithmetic_on_cpu, for the tests that check it against the tensor code).
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "common/mapping/hash_grid.h"
#include "common/mapping/hash_grid_kernels_launch.h"

namespace hislam {

// Whether this build has the CUDA kernels.
bool HashGridKernelsBuilt();

// Whether FusedHashGridEncode serves these inputs under these options: float32 points [N, 3] and table
// [L, T, F] on one device, T a power of two, L <= 32, F <= 8; on a CUDA device with options.cuda_kernels
// in a build with the kernels, or on the CPU with options.fused_arithmetic_on_cpu.
bool FusedHashGridApplies(const torch::Tensor& unit_points, const torch::Tensor& table,
                          const HashGridOptions& options);

// HashGridEncode(unit_points, table, resolutions) through the kernels (CUDA tensors) or their host loops
// (CPU tensors). resolutions: N_l per level, on the host. Differentiable w.r.t. both inputs, and both
// gradients are differentiable again (second order, as the normal loss needs; not third order).
// Throws c10::Error for inputs FusedHashGridApplies refuses (levels are checked by count, not by device) or
// a CUDA failure.
torch::Tensor FusedHashGridEncode(const torch::Tensor& unit_points, const torch::Tensor& table,
                                  const std::vector<int64_t>& resolutions);

// One pass of the kernels (hash_grid_kernels_launch.h) on tensors, for fused callers that build their own
// backward (field_kernels.cc): the arrays of hash_grid_kernels::Args as contiguous float32 tensors on the
// points' device, undefined where the pass does not use them. Accumulated outputs must be zeroed by the
// caller. Throws c10::Error on bad inputs or a CUDA failure.
struct HashGridPassTensors {
  torch::Tensor features_out, grad_features, grad_table, grad_points, grad_of_grad_points, out_grad_features,
      tangent_weights;
};
void RunHashGridPass(hash_grid_kernels::Pass pass, const std::vector<int64_t>& resolutions,
                     const torch::Tensor& unit_points, const torch::Tensor& table,
                     const HashGridPassTensors& io);

}  // namespace hislam
