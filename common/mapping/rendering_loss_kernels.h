// Torch face of the fused rendering-and-losses kernels (rendering_loss_kernels.cu,
// rendering_loss_kernels_math.h): RenderRays followed by ComputeMappingLosses as one autograd function of
// the samples' SDF, colour and SDF gradient, for the mapping iterations. Builds without HISLAM_WITH_CUDA
// have no kernels; there the same arithmetic still runs through host loops on CPU tensors
// (VolumeRenderingOptions::fused_arithmetic_on_cpu, for the tests that check it against the tensor code).
#pragma once

#include <torch/types.h>

#include "absl/status/statusor.h"
#include "common/mapping/mapping_losses.h"
#include "common/mapping/volume_rendering.h"

namespace hislam {

struct FusedRenderingLossInputs {
  torch::Tensor z;               // [R, S] sample depths, sorted along each ray
  torch::Tensor sdf;             // [R, S] metres
  torch::Tensor rgb;             // [R, S, 3]
  torch::Tensor gradient;        // [R, S, 3] SDF gradient (the normals are its normalisation); optional
  torch::Tensor target_colour;   // [R, 3]
  torch::Tensor target_depth;    // [R] (<= 0 or non-finite: none)
  torch::Tensor depth_variance;  // [R], optional
  torch::Tensor prior_normal;    // [R, 3] world frame, optional (the normal loss needs it and gradient)
};

// Whether this build has the CUDA kernels.
bool RenderingLossKernelsBuilt();

// Whether the fused function serves these inputs: float32 on one device (CUDA with
// rendering.cuda_kernels in a build with the kernels, or the CPU with rendering.fused_arithmetic_on_cpu),
// the shapes above with 1 to rendering_loss_kernels::kMaxSamples samples per ray, no gradient needed for z
// or the targets.
bool FusedRenderingLossApplies(const VolumeRenderingOptions& rendering, const FusedRenderingLossInputs& in);

// The losses of RenderRays(z, sdf, rgb, normals of gradient) + ComputeMappingLosses with those targets. Only
// `total` is differentiable (w.r.t. sdf, rgb and gradient); the terms are for logging. InvalidArgument for
// bad options or inputs FusedRenderingLossApplies refuses, Internal for a CUDA failure.
absl::StatusOr<MappingLosses> FusedRenderAndComputeLosses(const VolumeRenderingOptions& rendering,
                                                          const MappingLossOptions& losses,
                                                          const FusedRenderingLossInputs& in);

// The same losses through the fused kernels where FusedRenderingLossApplies, else through RenderRays +
// ComputeMappingLosses (every term differentiable there). `used_kernels` (if not null) says which ran.
// InvalidArgument for bad options or inputs.
absl::StatusOr<MappingLosses> RenderAndComputeLosses(const VolumeRenderingOptions& rendering,
                                                     const MappingLossOptions& losses,
                                                     const FusedRenderingLossInputs& in,
                                                     bool* used_kernels = nullptr);

}  // namespace hislam
