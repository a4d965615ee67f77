// The per-ray arithmetic of the fused rendering-and-losses kernels (rendering_loss_kernels.cu), callable
// from the kernels and from host code, so that the CPU tests check this exact arithmetic against RenderRays
// + ComputeMappingLosses and torch's autograd, and the GPU test only has the launches left to check.
//
// Gradients (one ray; hatted weights w^_i = w_i / W of the valid rays, W = sum w_i):
//   d/dC, d/dD, d/dN of the colour, depth and normal terms (N through N / |N|), then per sample
//   gamma_i = dC . c_i + dD z_i + dN . n_i,  d/dw_i = (gamma_i - sum_j w^_j gamma_j) / W,
//   d/ds_i = d/dw_i mask_i (sigma'(x) sigma(-x) - sigma(x) sigma'(-x)) / b  (Eq. (4), x = s_i / b), plus the
//   SDF and free-space terms' direct derivatives; d/dc_i = w^_i dC; d/dg_i through n_i = g_i / |g_i|.
// Each term is scaled by lambda / (its count of supervised rays), the counts of the first pass.
#pragma once

#include <cmath>
#include <cstdint>

#include "common/mapping/rendering_loss_kernels_launch.h"

#ifdef __CUDACC__
#define HISLAM_RAY_HOST_DEVICE __host__ __device__
#else
#define HISLAM_RAY_HOST_DEVICE
#endif

namespace hislam {
namespace rendering_loss_kernels {

HISLAM_RAY_HOST_DEVICE inline void AddTo(float* target, float value) {
#ifdef __CUDA_ARCH__
  atomicAdd(target, value);
#else
  *target += value;
#endif
}

HISLAM_RAY_HOST_DEVICE inline bool Finite(float x) {
#ifdef __CUDA_ARCH__
  return isfinite(x);
#else
  return std::isfinite(x);
#endif
}

HISLAM_RAY_HOST_DEVICE inline float Sigmoid(float x) { return 1.0f / (1.0f + expf(-x)); }
HISLAM_RAY_HOST_DEVICE inline float Sign(float x) { return x > 0.0f ? 1.0f : (x < 0.0f ? -1.0f : 0.0f); }

// v / sqrt(max(|v|^2, floor)) and the squared norm (SdfNormals, SafeUnit).
HISLAM_RAY_HOST_DEVICE inline float Unit(const float v[3], float floor, float out[3], float* norm) {
  const float squared = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  *norm = sqrtf(squared > floor ? squared : floor);
  for (int k = 0; k < 3; ++k) out[k] = v[k] / *norm;
  return squared;
}

// d loss / d v of out = Unit(v) for d loss / d out = u_bar (the clamp passes no gradient below the floor).
HISLAM_RAY_HOST_DEVICE inline void UnitBackward(const float out[3], float norm, float squared, float floor,
                                                const float u_bar[3], float v_bar[3]) {
  const float along = squared >= floor ? out[0] * u_bar[0] + out[1] * u_bar[1] + out[2] * u_bar[2] : 0.0f;
  for (int k = 0; k < 3; ++k) v_bar[k] = (u_bar[k] - out[k] * along) / norm;
}

inline constexpr float kNormalFloor = 1e-16f;  // SdfNormals' eps^2 (eps = 1e-8)
inline constexpr float kUnitFloor = 1e-12f;    // SafeUnit's floor in mapping_losses.cc

HISLAM_RAY_HOST_DEVICE inline void RayOne(const Args& a, int64_t r, Pass pass) {
  const int count = a.samples;
  const float* z = a.z + r * count;
  const float* s = a.sdf + r * count;
  const float* c = a.rgb + r * count * 3;
  const float* g = a.gradient != nullptr ? a.gradient + r * count * 3 : nullptr;
  const bool normals = g != nullptr && a.prior_normal != nullptr;
  // Eq. (4) with the first-surface mask.
  float z_limit = INFINITY;
  if (a.mask_beyond_first_surface && count >= 2) {
    for (int i = 0; i + 1 < count; ++i) {
      if (s[i] > 0.0f && s[i + 1] <= 0.0f) {
        z_limit = z[i] + a.first_surface_margin;
        break;
      }
    }
  }
  float w[kMaxSamples];
  float weight_sum = 0.0f;
  for (int i = 0; i < count; ++i) {
    const float x = s[i] / a.bell_width;
    w[i] = Sigmoid(x) * Sigmoid(-x) * (z[i] < z_limit ? 1.0f : 0.0f);
    weight_sum += w[i];
  }
  const bool valid = weight_sum >= a.min_weight_sum;
  const float clamped_sum = weight_sum > a.min_weight_sum ? weight_sum : a.min_weight_sum;
  // Eq. (5).
  float colour[3] = {0.0f, 0.0f, 0.0f}, depth = 0.0f, normal[3] = {0.0f, 0.0f, 0.0f};
  for (int i = 0; i < count; ++i) {
    const float hat = valid ? w[i] / clamped_sum : 0.0f;
    for (int k = 0; k < 3; ++k) colour[k] += hat * c[3 * i + k];
    depth += hat * z[i];
    if (normals) {
      float n[3], norm;
      Unit(g + 3 * i, kNormalFloor, n, &norm);
      for (int k = 0; k < 3; ++k) normal[k] += hat * n[k];
    }
  }
  // The terms' per-ray errors and supervision flags (errors are multiplied by the flag, so that a non-finite
  // value still poisons the total, as in the tensor code).
  const float* target_colour = a.target_colour + 3 * r;
  const float target_depth = a.target_depth[r];
  const bool has_depth = Finite(target_depth) && target_depth > 0.0f;
  const float surface_depth = has_depth ? target_depth : 0.0f;
  float error[kTerms], flag[kTerms];
  float colour_error = 0.0f;
  for (int k = 0; k < 3; ++k) colour_error += (colour[k] - target_colour[k]) * (colour[k] - target_colour[k]);
  error[0] = colour_error / 3.0f;
  flag[0] = valid ? 1.0f : 0.0f;
  float variance = 1.0f;
  if (a.depth_variance != nullptr && Finite(a.depth_variance[r])) variance = a.depth_variance[r];
  const float variance_floor = variance > a.min_depth_variance ? variance : a.min_depth_variance;
  error[1] = (depth - surface_depth) * (depth - surface_depth) / variance_floor;
  flag[1] = has_depth && valid ? 1.0f : 0.0f;
  float rendered[3] = {0.0f, 0.0f, 0.0f}, prior[3] = {0.0f, 0.0f, 0.0f}, rendered_norm = 1.0f,
        rendered_squared = 0.0f;
  error[2] = 0.0f;
  flag[2] = 0.0f;
  if (normals) {
    const float* p = a.prior_normal + 3 * r;
    const float prior_norm = sqrtf(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    const bool has_prior = Finite(prior_norm) && prior_norm > 1e-6f;
    const float masked[3] = {has_prior ? p[0] : 0.0f, has_prior ? p[1] : 0.0f, has_prior ? p[2] : 0.0f};
    float prior_unit_norm;
    Unit(masked, kUnitFloor, prior, &prior_unit_norm);
    rendered_squared = Unit(normal, kUnitFloor, rendered, &rendered_norm);
    float e = 1.0f;
    for (int k = 0; k < 3; ++k) e += fabsf(rendered[k] - prior[k]) - rendered[k] * prior[k];
    error[2] = e;
    flag[2] = has_prior && valid ? 1.0f : 0.0f;
  }
  // Eq. (8) and (9).
  const float tr = a.truncation;
  float band_count = 0.0f, front_count = 0.0f, band_sum = 0.0f, front_sum = 0.0f;
  for (int i = 0; i < count; ++i) {
    const float to_surface = surface_depth - z[i];
    const bool band = has_depth && fabsf(to_surface) <= tr;
    const bool front = has_depth && to_surface > tr;
    const float residual = a.free_space_in_truncation_units ? (s[i] - tr) / tr : s[i] - tr;
    band_count += band ? 1.0f : 0.0f;
    front_count += front ? 1.0f : 0.0f;
    band_sum += (s[i] - to_surface) * (s[i] - to_surface) * (band ? 1.0f : 0.0f);
    front_sum += residual * residual * (front ? 1.0f : 0.0f);
  }
  error[3] = band_sum / (band_count > 1.0f ? band_count : 1.0f);
  flag[3] = band_count > 0.0f ? 1.0f : 0.0f;
  error[4] = front_sum / (front_count > 1.0f ? front_count : 1.0f);
  flag[4] = front_count > 0.0f ? 1.0f : 0.0f;

  if (pass == Pass::kCount) {
    for (int k = 0; k < kTerms; ++k) {
      AddTo(a.sums + k, error[k] * flag[k]);
      AddTo(a.sums + kTerms + k, flag[k]);
    }
    return;
  }

  // Pass 2: the loss values (once) and this ray's gradients.
  float scale[kTerms];
  for (int k = 0; k < kTerms; ++k) {
    const float rays_with_term = a.counted_sums[kTerms + k];
    scale[k] = a.weight[k] / (rays_with_term > 1.0f ? rays_with_term : 1.0f);
  }
  if (r == 0) {
    float total = 0.0f;
    for (int k = 0; k < kTerms; ++k) {
      const float rays_with_term = a.counted_sums[kTerms + k];
      const float term = a.counted_sums[k] / (rays_with_term > 1.0f ? rays_with_term : 1.0f);
      a.terms[k] = term;
      total += a.weight[k] * term;
    }
    *a.total = total;
  }
  float colour_bar[3], normal_bar[3] = {0.0f, 0.0f, 0.0f};
  for (int k = 0; k < 3; ++k)
    colour_bar[k] = scale[0] * flag[0] * 2.0f * (colour[k] - target_colour[k]) / 3.0f;
  const float depth_bar = scale[1] * flag[1] * 2.0f * (depth - surface_depth) / variance_floor;
  if (normals) {
    float rendered_bar[3];
    for (int k = 0; k < 3; ++k)
      rendered_bar[k] = scale[2] * flag[2] * (Sign(rendered[k] - prior[k]) - prior[k]);
    UnitBackward(rendered, rendered_norm, rendered_squared, kUnitFloor, rendered_bar, normal_bar);
  }
  // gamma_i and its weighted mean.
  float gamma_mean = 0.0f;
  for (int i = 0; i < count; ++i) {
    float gamma = colour_bar[0] * c[3 * i] + colour_bar[1] * c[3 * i + 1] + colour_bar[2] * c[3 * i + 2] +
                  depth_bar * z[i];
    if (normals) {
      float n[3], norm;
      Unit(g + 3 * i, kNormalFloor, n, &norm);
      gamma += normal_bar[0] * n[0] + normal_bar[1] * n[1] + normal_bar[2] * n[2];
    }
    gamma_mean += (valid ? w[i] / clamped_sum : 0.0f) * gamma;
  }
  const float sdf_scale = scale[3] * flag[3] / (band_count > 1.0f ? band_count : 1.0f);
  const float free_scale = scale[4] * flag[4] / (front_count > 1.0f ? front_count : 1.0f) *
                           (a.free_space_in_truncation_units ? 1.0f / tr : 1.0f);
  for (int i = 0; i < count; ++i) {
    const float hat = valid ? w[i] / clamped_sum : 0.0f;
    float n[3] = {0.0f, 0.0f, 0.0f}, norm = 1.0f, squared = 0.0f;
    if (normals) squared = Unit(g + 3 * i, kNormalFloor, n, &norm);
    const float gamma = colour_bar[0] * c[3 * i] + colour_bar[1] * c[3 * i + 1] +
                        colour_bar[2] * c[3 * i + 2] + depth_bar * z[i] + normal_bar[0] * n[0] +
                        normal_bar[1] * n[1] + normal_bar[2] * n[2];
    const float w_bar = valid ? (gamma - gamma_mean) / clamped_sum : 0.0f;
    const float x = s[i] / a.bell_width;
    const float positive = Sigmoid(x), negative = Sigmoid(-x);
    const float bell_slope =
        (positive * (1.0f - positive) * negative - positive * negative * (1.0f - negative)) / a.bell_width;
    float s_bar = w_bar * (z[i] < z_limit ? 1.0f : 0.0f) * bell_slope;
    const float to_surface = surface_depth - z[i];
    const bool band = has_depth && fabsf(to_surface) <= tr;
    const bool front = has_depth && to_surface > tr;
    if (band) s_bar += sdf_scale * 2.0f * (s[i] - to_surface);
    if (front) s_bar += free_scale * 2.0f * (a.free_space_in_truncation_units ? (s[i] - tr) / tr : s[i] - tr);
    a.grad_sdf[r * count + i] = s_bar;
    for (int k = 0; k < 3; ++k) a.grad_rgb[(r * count + i) * 3 + k] = hat * colour_bar[k];
    if (normals) {
      const float n_bar[3] = {hat * normal_bar[0], hat * normal_bar[1], hat * normal_bar[2]};
      UnitBackward(n, norm, squared, kNormalFloor, n_bar, a.grad_gradient + (r * count + i) * 3);
    }
  }
}

}  // namespace rendering_loss_kernels
}  // namespace hislam
