// SDF volume rendering with bell-shaped weights (Sec. III-C, Eq. (4)-(5); Azinovic et al., Neural RGB-D
// Surface Reconstruction) and the per-ray sample depths of the depth-guided ray sampling.
//
// Eq. (4): w_i = sigmoid(s_i / b) * sigmoid(-s_i / b), normalised per ray; Eq. (5): C = sum w_i c_i,
// D = sum w_i z_i, N = sum w_i n_i.
//
// Bell width b. The paper writes b = tr (10 cm). With an SDF in metres that bell is too wide: a free-space
// sample (s = tr, the target of Eq. (9)) keeps sigmoid(1) sigmoid(-1) = 0.197 of the peak 0.25, so the 32
// uniform samples in front of a surface dominate and the rendered depth drifts towards the ray's middle. The
// released code of this family (Co-SLAM, whose 11 + 32 sampling and loss weights HI-SLAM adopts) predicts the
// SDF in units of tr and divides that by tr again, i.e. a metric bell width tr * tr / 1 m = 1 cm for
// tr = 10 cm. We keep the SDF in metres and make the width its own option, default 0.01 m: free-space
// samples then weigh 1.8e-4 of the peak and the band samples (2 cm apart) resolve the zero crossing.
//
// First-surface mask (Azinovic et al., Co-SLAM): samples farther than first_surface_margin_m behind the first
// front-to-back zero crossing (s_i > 0 >= s_{i+1}) get zero weight, so surfaces behind the first one (the
// back of an object, a wall behind) do not add a second peak. Rays without a crossing keep all samples.
//
// Sample depths (SampleDepthsAlongRays): z is the depth coordinate along the ray (the caller forms points as
// origin + z * direction with the direction's camera-z component 1), the quantity of the depth maps. A ray
// with an estimated depth D gets num_band_samples in [D - band, D + band] (band = the truncation distance)
// and num_uniform_samples in [near, far]; a ray without one (D <= 0 or not finite) gets all samples uniform
// in [near, far], so every ray has the same count. Each set is stratified: sample i lies in stratum [i, i +
// 1) / count, at its centre (stratified = false) or uniformly jittered inside it (stratified = true, drawn
// from `generator`, on its device and moved to the depths' device, or from torch's default generator when it
// is undefined). Band samples are clamped to >= near. Output sorted along each ray.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/types.h>

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

struct VolumeRenderingOptions {
  // Width b of the bell in Eq. (4), metres. Default 0.01 (see the file comment for why not tr = 0.10).
  double bell_width_m = 0.01;
  // Zero weight for samples more than first_surface_margin_m behind the first zero crossing. Default on,
  // margin 0.10 m (the truncation distance).
  bool mask_beyond_first_surface = true;
  double first_surface_margin_m = 0.10;
  // Rays whose (masked) weight sum is below this are invalid: their weights, colour, depth and normal are 0
  // (all samples far from any surface; nothing to render). Default 1e-8.
  double min_weight_sum = 1e-8;
  // CUDA builds on a CUDA device: the mapping iterations render and compute their losses with the fused
  // kernels of rendering_loss_kernels.h (RenderRays + ComputeMappingLosses and their gradients in two
  // launches instead of some two hundred autograd ops); false keeps the tensor code (the CPU path and the
  // reference). Default true.
  bool cuda_kernels = true;
  // Tests only: run those kernels' arithmetic through host loops on CPU tensors. Default false.
  bool fused_arithmetic_on_cpu = false;

  absl::Status Validate() const;
};

struct RenderedRays {
  torch::Tensor colour;   // [R, 3]
  torch::Tensor depth;    // [R]
  torch::Tensor normal;   // [R, 3], only when normals were given (not re-normalised: |N| <= 1)
  torch::Tensor weights;  // [R, S] normalised weights
  torch::Tensor valid;    // [R] bool: weight sum >= min_weight_sum
};

// Eq. (4) without normalisation: sigmoid(s / b) sigmoid(-s / b), elementwise. Peak 0.25 at s = 0.
torch::Tensor BellWeights(const torch::Tensor& sdf, double bell_width_m);

// z: [R, S] sample depths sorted along each ray; sdf: [R, S] metres; colour: [R, S, 3]; normals: [R, S, 3]
// unit normals or an undefined tensor. All on one device. InvalidArgument for bad shapes.
absl::StatusOr<RenderedRays> RenderRays(const VolumeRenderingOptions& options, const torch::Tensor& z,
                                        const torch::Tensor& sdf, const torch::Tensor& colour,
                                        const torch::Tensor& normals = torch::Tensor());

struct DepthSampleOptions {
  int64_t num_band_samples = 11;     // M_d around the estimated depth (paper: 11)
  int64_t num_uniform_samples = 32;  // M_u between near and far (paper: 32)
  double band_half_width_m = 0.10;   // band [D - w, D + w]; default the truncation distance tr
  double near_m = 0.1;               // uniform range, metres; set per dataset
  double far_m = 5.0;                // (Co-SLAM's Replica far plane is 5 m; use the scene's depth range)
  bool stratified = true;            // jitter inside strata (training); false: stratum centres

  absl::Status Validate() const;
  int64_t SamplesPerRay() const { return num_band_samples + num_uniform_samples; }
};

// depth: [R] estimated depth per ray (<= 0 or non-finite: none), float. Returns [R, SamplesPerRay()] sorted
// sample depths on the depth's device and dtype. InvalidArgument for a bad shape.
absl::StatusOr<torch::Tensor> SampleDepthsAlongRays(const DepthSampleOptions& options,
                                                    const torch::Tensor& depth,
                                                    const at::Generator& generator = at::Generator());

// The jitter SampleDepthsAlongRays draws, drawn ahead: [R, 2 * SamplesPerRay()] uniform in (0, 1) (band,
// uniform, and the all-uniform samples of rays without depth), on the generator's device (or
// tensor_options' device with torch's default generator); undefined when not stratified. A caller that runs
// many iterations draws theirs at once and uploads them together (one host-to-device copy, which waits for
// the device, instead of three per iteration).
torch::Tensor DrawDepthSampleJitter(const DepthSampleOptions& options, int64_t rays,
                                    const torch::TensorOptions& tensor_options,
                                    const at::Generator& generator = at::Generator());
// SampleDepthsAlongRays with that jitter (on the depths' device; ignored when not stratified).
// InvalidArgument for a bad shape.
absl::StatusOr<torch::Tensor> SampleDepthsAlongRaysWithJitter(const DepthSampleOptions& options,
                                                              const torch::Tensor& depth,
                                                              const torch::Tensor& jitter);

}  // namespace hislam
