// The per-point arithmetic of the fused neural-field kernels (field_kernels.cu), callable from the kernels
// and from host code, so that the CPU tests check this exact arithmetic against the tensor code
// (neural_field.cc, sdf_network.cc, positional_encoding.cc and torch's autograd) and the GPU test only has
// the launches left to check.
//
// Notation (one point). z = [gamma(u), h_hash(u)] is the SDF network's input; a1 = W1 z + b1, h1 = act(a1),
// a2 = W2 h1 + b2, h2 = act(a2), o = W3 h2 + b3 with s = o_0 (Eq. (2)) and feature o_1.. The SDF gradient is
//   g = dz/dx^T W1^T (act'(a1) * W2^T (act'(a2) * w3)),   w3 = W3's first row.
// Backward. The loss reaches g only through <g_bar, g> = d s / d x . g_bar, the derivative of s along
// g_bar; its parameter gradient is that of a forward-mode tangent: z' = dz/dx g_bar, a1' = W1 z',
// h1' = act'(a1) a1', a2' = W2 h1', h2' = act'(a2) a2', <g_bar, g> = w3 . h2'. Reverse mode through both the
// primal and the tangent chain gives, with adjoints written bar:
//   a2_bar  = act'(a2) (W3^T o_bar) + act''(a2) a2' w3        a2'_bar = act'(a2) w3 = d2
//   a1_bar  = act'(a1) (W2^T a2_bar) + act''(a1) a1' (W2^T d2)  a1'_bar = act'(a1) W2^T d2 = d1
//   dW3 = o_bar h2^T + e_0 h2'^T,  dW2 = a2_bar h1^T + d2 h1'^T,  dW1 = a1_bar z^T + d1 z'^T,
//   z_bar = W1^T a1_bar (into the table with the trilinear weights), and the tangent's table term
//   (d w_c / d u . g_bar) (W1^T d1)_hash, where W1^T d1 is the forward's gradient weight e.
// Each sum over points of an outer product is one GEMM of the rows the backward pass writes.
#pragma once

#include <cmath>
#include <cstdint>

#include "common/mapping/field_kernels_launch.h"

#ifdef __CUDACC__
#define HISLAM_FIELD_HOST_DEVICE __host__ __device__
#else
#define HISLAM_FIELD_HOST_DEVICE
#endif

namespace hislam {
namespace field_kernels {

HISLAM_FIELD_HOST_DEVICE inline float Activate(const Mlp& m, float x) {
  if (m.activation == Activation::kRelu) return x > 0.0f ? x : 0.0f;
  const float bx = m.beta * x;
  return bx > 20.0f ? x : log1pf(expf(bx)) / m.beta;
}

// act'(x), as torch's threshold / softplus backward.
HISLAM_FIELD_HOST_DEVICE inline float ActivationSlope(const Mlp& m, float x) {
  if (m.activation == Activation::kRelu) return x > 0.0f ? 1.0f : 0.0f;
  const float bx = m.beta * x;
  if (bx > 20.0f) return 1.0f;
  const float e = expf(bx);
  return e / (e + 1.0f);
}

// act''(x) (ReLU: 0; softplus: beta e / (e + 1)^2, 0 beyond the threshold, as torch's double backward).
HISLAM_FIELD_HOST_DEVICE inline float ActivationCurvature(const Mlp& m, float x) {
  if (m.activation == Activation::kRelu) return 0.0f;
  const float bx = m.beta * x;
  if (bx > 20.0f) return 0.0f;
  const float e = expf(bx);
  return m.beta * e / ((e + 1.0f) * (e + 1.0f));
}

// y = W x + b (b may be null), W [out, in].
HISLAM_FIELD_HOST_DEVICE inline void Dense(const float* w, const float* b, int in, int out, const float* x,
                                           float* y) {
  for (int j = 0; j < out; ++j) {
    float s = b != nullptr ? b[j] : 0.0f;
    const float* row = w + j * in;
    for (int i = 0; i < in; ++i) s += row[i] * x[i];
    y[j] = s;
  }
}

// x_bar = W^T y_bar, W [out, in].
HISLAM_FIELD_HOST_DEVICE inline void DenseTransposed(const float* w, int in, int out, const float* y_bar,
                                                     float* x_bar) {
  for (int i = 0; i < in; ++i) x_bar[i] = 0.0f;
  for (int j = 0; j < out; ++j) {
    const float* row = w + j * in;
    const float y = y_bar[j];
    for (int i = 0; i < in; ++i) x_bar[i] += row[i] * y;
  }
}

// gamma(u) into z[0, encoding_dim) and each channel's derivative w.r.t. the one axis it depends on
// (slope, axis), the layout of positional_encoding.cc.
HISLAM_FIELD_HOST_DEVICE inline void EncodePoint(const Args& a, const float u[3], float* z, float* slope,
                                                 int* axis) {
  const float v[3] = {u[0] * 2.0f - 1.0f, u[1] * 2.0f - 1.0f, u[2] * 2.0f - 1.0f};
  int i = 0;
  if (a.include_input) {
    for (int d = 0; d < 3; ++d, ++i) {
      z[i] = v[d];
      slope[i] = 2.0f;
      axis[i] = d;
    }
  }
  for (int k = 0; k < a.num_frequencies; ++k) {
    // 2^k pi with pi rounded to float first, as torch multiplies a float tensor by a double scalar.
    const float f = static_cast<float>(1 << k) * static_cast<float>(M_PI);
    for (int d = 0; d < 3; ++d) {
      const float arg = v[d] * f;
      const float s = sinf(arg), c = cosf(arg);
      z[i + d] = s;
      slope[i + d] = c * f * 2.0f;
      axis[i + d] = d;
      z[i + 3 + d] = c;
      slope[i + 3 + d] = -s * f * 2.0f;
      axis[i + 3 + d] = d;
    }
    i += 6;
  }
}

// The forward of one point that both passes need.
struct PointForward {
  bool inside;
  float u[3];
  float z[kMaxInput];  // [gamma, hash]
  float slope[kMaxEncoding];
  int axis[kMaxEncoding];
  float a1[kHidden], a2[kHidden], h1[kHidden], h2[kHidden];
  float o[kMaxSdfOutput];
  float colour_in[kMaxInput];  // [gamma, feature]
  float c1[kHidden], c2[kHidden], k1[kHidden], k2[kHidden];
  float rgb[3];
};

HISLAM_FIELD_HOST_DEVICE inline void RunForward(const Args& a, int64_t n, PointForward* p) {
  p->inside = a.inside[n];
  for (int d = 0; d < 3; ++d) p->u[d] = a.unit_points[3 * n + d];
  const int e = a.encoding_dim;
  EncodePoint(a, p->u, p->z, p->slope, p->axis);
  const float* hash = a.hash_features + n * a.hash_dim;
  for (int m = 0; m < a.hash_dim; ++m) p->z[e + m] = hash[m];
  const Mlp& s = a.sdf;
  Dense(s.weight[0], s.bias[0], s.input_dim, kHidden, p->z, p->a1);
  for (int j = 0; j < kHidden; ++j) p->h1[j] = Activate(s, p->a1[j]);
  Dense(s.weight[1], s.bias[1], kHidden, kHidden, p->h1, p->a2);
  for (int j = 0; j < kHidden; ++j) p->h2[j] = Activate(s, p->a2[j]);
  Dense(s.weight[2], s.bias[2], kHidden, s.output_dim, p->h2, p->o);
  for (int i = 0; i < e; ++i) p->colour_in[i] = p->z[i];
  for (int m = 0; m < a.feature_dim; ++m) p->colour_in[e + m] = p->o[1 + m];
  const Mlp& c = a.colour;
  Dense(c.weight[0], c.bias[0], c.input_dim, kHidden, p->colour_in, p->c1);
  for (int j = 0; j < kHidden; ++j) p->k1[j] = Activate(c, p->c1[j]);
  Dense(c.weight[1], c.bias[1], kHidden, kHidden, p->k1, p->c2);
  for (int j = 0; j < kHidden; ++j) p->k2[j] = Activate(c, p->c2[j]);
  float logit[3];
  Dense(c.weight[2], c.bias[2], kHidden, 3, p->k2, logit);
  for (int j = 0; j < 3; ++j) p->rgb[j] = 1.0f / (1.0f + expf(-logit[j]));
}

HISLAM_FIELD_HOST_DEVICE inline void ForwardOne(const Args& a, int64_t n) {
  PointForward p;
  RunForward(a, n, &p);
  a.sdf_out[n] = p.inside ? p.o[0] : a.outside_sdf;
  for (int m = 0; m < a.feature_dim; ++m) a.feature_out[n * a.feature_dim + m] = p.o[1 + m];
  for (int j = 0; j < 3; ++j) a.rgb_out[3 * n + j] = p.rgb[j];
  if (a.gradient_out == nullptr) return;
  float* weights = a.hash_gradient_weights + n * a.hash_dim;
  float* gradient = a.gradient_out + 3 * n;
  if (!p.inside) {  // the constant outside SDF has no gradient
    for (int m = 0; m < a.hash_dim; ++m) weights[m] = 0.0f;
    for (int d = 0; d < 3; ++d) gradient[d] = 0.0f;
    return;
  }
  const Mlp& s = a.sdf;
  float d2[kHidden], d1[kHidden];
  for (int j = 0; j < kHidden; ++j) d2[j] = ActivationSlope(s, p.a2[j]) * s.weight[2][j];
  DenseTransposed(s.weight[1], kHidden, kHidden, d2, d1);
  for (int j = 0; j < kHidden; ++j) d1[j] *= ActivationSlope(s, p.a1[j]);
  float e0[kMaxInput];
  DenseTransposed(s.weight[0], s.input_dim, kHidden, d1, e0);
  float g[3] = {0.0f, 0.0f, 0.0f};
  for (int i = 0; i < a.encoding_dim; ++i) g[p.axis[i]] += e0[i] * p.slope[i];
  for (int d = 0; d < 3; ++d) gradient[d] = g[d] * a.inv_extent;
  for (int m = 0; m < a.hash_dim; ++m) weights[m] = e0[a.encoding_dim + m] * a.inv_extent;
}

// Writes row r of a layer: [input, bias_one] and its adjoint.
HISLAM_FIELD_HOST_DEVICE inline void WriteRow(float* rows, float* adjoints, int64_t r, int in, int out,
                                              const float* input, float bias_one, const float* adjoint) {
  float* row = rows + r * (in + 1);
  for (int i = 0; i < in; ++i) row[i] = input[i];
  row[in] = bias_one;
  float* adj = adjoints + r * out;
  for (int j = 0; j < out; ++j) adj[j] = adjoint[j];
}

HISLAM_FIELD_HOST_DEVICE inline void BackwardOne(const Args& a, int64_t n) {
  PointForward p;
  RunForward(a, n, &p);
  const int e = a.encoding_dim;
  // Colour network (Eq. (3)): sigmoid, then the two hidden layers.
  const Mlp& c = a.colour;
  float logit_bar[3];
  for (int j = 0; j < 3; ++j) logit_bar[j] = a.grad_rgb[3 * n + j] * p.rgb[j] * (1.0f - p.rgb[j]);
  WriteRow(a.colour_rows[2], a.colour_adjoints[2], n, kHidden, 3, p.k2, 1.0f, logit_bar);
  float c2_bar[kHidden], c1_bar[kHidden];
  DenseTransposed(c.weight[2], kHidden, 3, logit_bar, c2_bar);
  for (int j = 0; j < kHidden; ++j) c2_bar[j] *= ActivationSlope(c, p.c2[j]);
  WriteRow(a.colour_rows[1], a.colour_adjoints[1], n, kHidden, kHidden, p.k1, 1.0f, c2_bar);
  DenseTransposed(c.weight[1], kHidden, kHidden, c2_bar, c1_bar);
  for (int j = 0; j < kHidden; ++j) c1_bar[j] *= ActivationSlope(c, p.c1[j]);
  WriteRow(a.colour_rows[0], a.colour_adjoints[0], n, c.input_dim, kHidden, p.colour_in, 1.0f, c1_bar);
  float colour_in_bar[kMaxInput];
  DenseTransposed(c.weight[0], c.input_dim, kHidden, c1_bar, colour_in_bar);

  // SDF network: the primal adjoint of its output.
  const Mlp& s = a.sdf;
  float o_bar[kMaxSdfOutput];
  o_bar[0] = p.inside ? a.grad_sdf[n] : 0.0f;
  for (int m = 0; m < a.feature_dim; ++m) {
    o_bar[1 + m] =
        colour_in_bar[e + m] + (a.grad_feature != nullptr ? a.grad_feature[n * a.feature_dim + m] : 0.0f);
  }
  // The tangent along g_bar (zero outside, where the SDF is constant).
  const bool tangent = a.grad_gradient != nullptr;
  const bool active = tangent && p.inside;
  float z_dot[kMaxInput], a1_dot[kHidden], h1_dot[kHidden], a2_dot[kHidden], h2_dot[kHidden];
  if (active) {
    const float* g_bar = a.grad_gradient + 3 * n;
    for (int i = 0; i < e; ++i) z_dot[i] = p.slope[i] * g_bar[p.axis[i]] * a.inv_extent;
    const float* hash_tangent = a.hash_tangent + n * a.hash_dim;
    for (int m = 0; m < a.hash_dim; ++m) z_dot[e + m] = hash_tangent[m] * a.inv_extent;
    Dense(s.weight[0], nullptr, s.input_dim, kHidden, z_dot, a1_dot);
    for (int j = 0; j < kHidden; ++j) h1_dot[j] = ActivationSlope(s, p.a1[j]) * a1_dot[j];
    Dense(s.weight[1], nullptr, kHidden, kHidden, h1_dot, a2_dot);
    for (int j = 0; j < kHidden; ++j) h2_dot[j] = ActivationSlope(s, p.a2[j]) * a2_dot[j];
  } else {
    for (int i = 0; i < s.input_dim; ++i) z_dot[i] = 0.0f;
    for (int j = 0; j < kHidden; ++j) a1_dot[j] = h1_dot[j] = a2_dot[j] = h2_dot[j] = 0.0f;
  }
  const int64_t tangent_row = a.points + n;
  // Layer 3.
  WriteRow(a.sdf_rows[2], a.sdf_adjoints[2], n, kHidden, s.output_dim, p.h2, 1.0f, o_bar);
  if (tangent) {
    float unit[kMaxSdfOutput];
    for (int j = 0; j < s.output_dim; ++j) unit[j] = 0.0f;
    unit[0] = active ? 1.0f : 0.0f;
    WriteRow(a.sdf_rows[2], a.sdf_adjoints[2], tangent_row, kHidden, s.output_dim, h2_dot, 0.0f, unit);
  }
  // Layer 2.
  float h2_bar[kHidden], a2_bar[kHidden], d2[kHidden];
  DenseTransposed(s.weight[2], kHidden, s.output_dim, o_bar, h2_bar);
  for (int j = 0; j < kHidden; ++j) {
    const float w3 = s.weight[2][j];
    a2_bar[j] = ActivationSlope(s, p.a2[j]) * h2_bar[j] +
                (active ? ActivationCurvature(s, p.a2[j]) * a2_dot[j] * w3 : 0.0f);
    d2[j] = active ? ActivationSlope(s, p.a2[j]) * w3 : 0.0f;
  }
  WriteRow(a.sdf_rows[1], a.sdf_adjoints[1], n, kHidden, kHidden, p.h1, 1.0f, a2_bar);
  if (tangent) WriteRow(a.sdf_rows[1], a.sdf_adjoints[1], tangent_row, kHidden, kHidden, h1_dot, 0.0f, d2);
  // Layer 1.
  float h1_bar[kHidden], q1[kHidden], a1_bar[kHidden], d1[kHidden];
  DenseTransposed(s.weight[1], kHidden, kHidden, a2_bar, h1_bar);
  DenseTransposed(s.weight[1], kHidden, kHidden, d2, q1);
  for (int j = 0; j < kHidden; ++j) {
    const float slope = ActivationSlope(s, p.a1[j]);
    a1_bar[j] = slope * h1_bar[j] + (active ? ActivationCurvature(s, p.a1[j]) * a1_dot[j] * q1[j] : 0.0f);
    d1[j] = slope * q1[j];
  }
  WriteRow(a.sdf_rows[0], a.sdf_adjoints[0], n, s.input_dim, kHidden, p.z, 1.0f, a1_bar);
  if (tangent) WriteRow(a.sdf_rows[0], a.sdf_adjoints[0], tangent_row, s.input_dim, kHidden, z_dot, 0.0f, d1);
  // d loss / d hash features (the primal part of the table's gradient).
  float z_bar[kMaxInput];
  DenseTransposed(s.weight[0], s.input_dim, kHidden, a1_bar, z_bar);
  float* hash_adjoint = a.hash_adjoint + n * a.hash_dim;
  for (int m = 0; m < a.hash_dim; ++m) hash_adjoint[m] = z_bar[e + m];
}

template <Pass kPass>
HISLAM_FIELD_HOST_DEVICE inline void RunOne(const Args& a, int64_t n) {
  if constexpr (kPass == Pass::kForward) {
    ForwardOne(a, n);
  } else {
    BackwardOne(a, n);
  }
}

}  // namespace field_kernels
}  // namespace hislam
