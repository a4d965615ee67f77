// Torch face of the fused neural-field kernels (field_kernels.cu, field_kernels_math.h): the whole
// NeuralField query of the mapping iterations (hash grid, positional encoding, SDF and colour networks, the
// SDF gradient) as one autograd function whose backward includes the normal loss's double backward. Builds
// without HISLAM_WITH_CUDA have no kernels; there the same arithmetic still runs through host loops on CPU
// tensors (NeuralFieldOptions::fused_arithmetic_on_cpu, for the tests that check it against the tensor
// code).
#pragma once

#include <torch/types.h>

#include <array>
#include <cstdint>
#include <vector>

#include "common/mapping/field_kernels_launch.h"
#include "common/mapping/positional_encoding.h"

namespace hislam {

// What the kernels read of a field besides its tensors: the grid's resolutions and the networks' settings
// (the fused autograd function keeps these for its backward).
struct FusedFieldSettings {
  std::vector<int64_t> resolutions;  // N_l per level
  field_kernels::Activation sdf_activation = field_kernels::Activation::kSoftplus;
  field_kernels::Activation colour_activation = field_kernels::Activation::kRelu;
  double sdf_beta = 100.0, colour_beta = 100.0;
  PositionalEncodingOptions positional_encoding;
  double inv_extent = 1.0;  // d u / d x
  double outside_sdf_m = 0.1;
};

// What the kernels read of a field: its tensors (float32, contiguous, on one device) and settings.
struct FusedFieldParameters {
  torch::Tensor table;                                // [L, T, F] (HashGrid::table())
  std::array<torch::Tensor, 3> sdf_weight, sdf_bias;  // [out, in], [out] per layer
  std::array<torch::Tensor, 3> colour_weight, colour_bias;
  FusedFieldSettings settings;
};

struct FusedFieldOutputs {
  torch::Tensor sdf;       // [N] (outside_sdf_m outside)
  torch::Tensor feature;   // [N, feature_dim]
  torch::Tensor rgb;       // [N, 3]
  torch::Tensor gradient;  // [N, 3] world d sdf / d x (zero outside); empty [0, 3] without need_gradient
};

// Whether this build has the CUDA kernels.
bool FieldKernelsBuilt();

// sum_r adjoints[:, r] rows[:, r]^T for adjoints [out, R] and rows [in, R]: a layer's weight gradient from
// the rows the fused backward writes. On CUDA float32 tensors of out <= field_kernels::kHidden and in <=
// kMaxInput + 1 whose rows are contiguous, 16-byte aligned and a multiple of 4 floats apart, a kernel
// (field_kernels::LaunchOuterProductSum says why; its order of additions varies from run to run), else one
// GEMM.
torch::Tensor SumOfOuterProducts(const torch::Tensor& adjoints, const torch::Tensor& rows);

// Whether the kernels serve these parameters and points: float32 on one device (CUDA with cuda_kernels in
// a build with the kernels, or the CPU with on_cpu), networks of two hidden layers of
// field_kernels::kHidden units, encoding + hash features <= kMaxInput, a hash grid FusedHashGridApplies
// takes, and unit points that do not require a gradient themselves (pose refinement needs the tensor code).
bool FusedFieldApplies(const FusedFieldParameters& parameters, const torch::Tensor& unit_points,
                       bool cuda_kernels, bool on_cpu);

// The field at normalised points (HashGrid::Normalize's output and `inside` flags). Differentiable w.r.t.
// the table and every weight, to first order (a loss on the outputs may use the gradient output: its
// backward is the double backward; create_graph through this backward is not supported). Throws c10::Error
// for inputs FusedFieldApplies refuses or a CUDA failure.
FusedFieldOutputs FusedFieldQuery(const FusedFieldParameters& parameters, const torch::Tensor& unit_points,
                                  const torch::Tensor& inside, bool need_gradient);

}  // namespace hislam
