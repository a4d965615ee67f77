// Plain-C++ interface of the fused rendering-and-losses kernels (rendering_loss_kernels.cu): no torch and
// no CUDA types. One thread per ray runs RenderRays (Eq. (4)-(5), with the first-surface mask) and the five
// losses of ComputeMappingLosses (Eq. (6)-(10)) and, in the second pass, their analytic gradients w.r.t. the
// samples' SDF, colour and SDF gradient. Two passes because every term is a mean over the rays that have
// its supervision, and whether a ray is valid depends on its rendering weights: the first pass counts (and
// sums the per-ray errors), the second scales each ray's gradient by the counts. Arrays are contiguous
// float32 on the device (bool where named); "stream" is a cudaStream_t.
#pragma once

#include <cstdint>
#include <string>

namespace hislam {
namespace rendering_loss_kernels {

inline constexpr int kMaxSamples = 128;
// sums[]: the per-term numerators (sum over supervised rays of the per-ray error), then the counts.
inline constexpr int kTerms = 5;  // colour, depth, normal, sdf, free space
inline constexpr int kSums = 2 * kTerms;

struct Args {
  int64_t rays = 0;
  int samples = 0;
  // VolumeRenderingOptions.
  float bell_width = 0.01f;
  bool mask_beyond_first_surface = true;
  float first_surface_margin = 0.1f;
  float min_weight_sum = 1e-8f;
  // MappingLossOptions.
  float weight[kTerms] = {};  // lambda_c, lambda_d, lambda_n, lambda_sdf, lambda_fs
  float truncation = 0.1f;
  float min_depth_variance = 1e-4f;
  bool free_space_in_truncation_units = true;
  // Inputs: z, sdf [R, S]; rgb [R, S, 3]; gradient [R, S, 3] (the SDF gradient, whose normalisation are the
  // normals; null: no normal loss); targets [R, 3], [R], [R] (null: variance 1), [R, 3] (null: no normal
  // loss).
  const float* z = nullptr;
  const float* sdf = nullptr;
  const float* rgb = nullptr;
  const float* gradient = nullptr;
  const float* target_colour = nullptr;
  const float* target_depth = nullptr;
  const float* depth_variance = nullptr;
  const float* prior_normal = nullptr;
  // Pass 1 accumulates sums (zeroed by the caller). Pass 2 writes total [1] and terms [5] (from ray 0's
  // thread) and the gradients of the total: grad_sdf [R, S], grad_rgb [R, S, 3], grad_gradient [R, S, 3]
  // (with gradient and prior_normal only).
  float* sums = nullptr;
  const float* counted_sums = nullptr;  // pass 2: pass 1's sums
  float* total = nullptr;
  float* terms = nullptr;
  float* grad_sdf = nullptr;
  float* grad_rgb = nullptr;
  float* grad_gradient = nullptr;
};

enum class Pass : int { kCount, kGradient };

// Launches a pass on the stream; an empty string on success, else CUDA's error message.
std::string LaunchPass(Pass pass, const Args& args, void* stream);

}  // namespace rendering_loss_kernels
}  // namespace hislam
