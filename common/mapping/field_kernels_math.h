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
// Each sum over points of an outer product is formed from the rows the backward passes write
// (SumOfOuterProducts in field_kernels.h).
#pragma once

#include <cmath>
#include <cstdint>

#include "common/mapping/field_kernels_launch.h"

#ifdef __CUDACC__
#define HISLAM_FIELD_HOST_DEVICE __host__ __device__
#else
#define HISLAM_FIELD_HOST_DEVICE
#endif
// Loop unrolling for the device compiler (the host compiler does not know the pragma). See the comment above
// HiddenLayer for which loops are unrolled.
#if defined(__CUDA_ARCH__)
#define HISLAM_FIELD_UNROLL _Pragma("unroll")
#define HISLAM_FIELD_NO_UNROLL _Pragma("unroll 1")
#else
#define HISLAM_FIELD_UNROLL
#define HISLAM_FIELD_NO_UNROLL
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

// Calls visit(i, channel, slope, axis) for every channel i of gamma(u) (the layout of
// positional_encoding.cc: 2u - 1 if include_input, then per frequency k the sines of the three axes and their
// cosines), with its derivative `slope` w.r.t. the one axis it depends on. One sincosf serves a frequency and
// axis's sine and cosine channel: walking the channels one at a time computed every sincosf twice, a sizeable
// part of the kernels' arithmetic. The channels are computed when used instead of kept in arrays: per-thread
// arrays indexed at run time live in local memory, and that traffic, not the arithmetic, bounded the first
// version. 2^k pi has pi rounded to float first, as torch multiplies a float tensor by a double scalar.
template <typename Visit>
HISLAM_FIELD_HOST_DEVICE inline void ForEachEncodingChannel(const Args& a, const float v[3], Visit&& visit) {
  int i = 0;
  if (a.include_input) {
    HISLAM_FIELD_UNROLL
    for (int d = 0; d < 3; ++d) visit(i + d, v[d], 2.0f, d);
    i += 3;
  }
  HISLAM_FIELD_NO_UNROLL
  for (int k = 0; k < a.num_frequencies; ++k) {
    const float f = static_cast<float>(1 << k) * static_cast<float>(M_PI);
    HISLAM_FIELD_NO_UNROLL
    for (int d = 0; d < 3; ++d) {
      float sine, cosine;
      sincosf(v[d] * f, &sine, &cosine);
      visit(i + d, sine, cosine * f * 2.0f, d);
      visit(i + 3 + d, cosine, -sine * f * 2.0f, d);
    }
    i += 6;
  }
}

// The layers below keep their output vector in registers (fully unrolled over it) and walk the input one
// entry at a time (a loop that is not unrolled: unrolling both ways lets the compiler hoist a thousand
// weight loads and spill). The input is read from a per-thread array, a few dozen local-memory reads.

// y = W x + b for the kHidden x kHidden layer.
HISLAM_FIELD_HOST_DEVICE inline void HiddenLayer(const float* w, const float* b, const float* x, float* y) {
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) y[j] = b != nullptr ? b[j] : 0.0f;
  HISLAM_FIELD_NO_UNROLL
  for (int i = 0; i < kHidden; ++i) {
    const float xi = x[i];
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) y[j] += w[j * kHidden + i] * xi;
  }
}

// x_bar = W^T y_bar for the kHidden x kHidden layer.
HISLAM_FIELD_HOST_DEVICE inline void HiddenLayerTransposed(const float* w, const float* y_bar, float* x_bar) {
  HISLAM_FIELD_UNROLL
  for (int i = 0; i < kHidden; ++i) x_bar[i] = 0.0f;
  HISLAM_FIELD_NO_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    const float yj = y_bar[j];
    HISLAM_FIELD_UNROLL
    for (int i = 0; i < kHidden; ++i) x_bar[i] += w[j * kHidden + i] * yj;
  }
}

// o = W3 h + b3 for an output layer of `out` <= kMaxSdfOutput units (entries beyond `out` are 0).
HISLAM_FIELD_HOST_DEVICE inline void OutputLayer(const Mlp& m, const float* h, float* o) {
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kMaxSdfOutput; ++j) o[j] = j < m.output_dim ? m.bias[2][j] : 0.0f;
  HISLAM_FIELD_NO_UNROLL
  for (int i = 0; i < kHidden; ++i) {
    const float hi = h[i];
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kMaxSdfOutput; ++j) {
      if (j < m.output_dim) o[j] += m.weight[2][j * kHidden + i] * hi;
    }
  }
}

// h_bar = W3^T o_bar.
HISLAM_FIELD_HOST_DEVICE inline void OutputLayerTransposed(const Mlp& m, const float* o_bar, float* h_bar) {
  HISLAM_FIELD_UNROLL
  for (int i = 0; i < kHidden; ++i) h_bar[i] = 0.0f;
  HISLAM_FIELD_NO_UNROLL
  for (int j = 0; j < m.output_dim; ++j) {
    const float oj = o_bar[j];
    HISLAM_FIELD_UNROLL
    for (int i = 0; i < kHidden; ++i) h_bar[i] += m.weight[2][j * kHidden + i] * oj;
  }
}

// Rows and adjoints are stored transposed ([in + 1, R] and [out, R], rows `pitch` apart): thread n writes
// entry (n, i) at i * pitch + n, so that a warp's writes are contiguous.
HISLAM_FIELD_HOST_DEVICE inline void Put(float* buffer, int64_t pitch, int64_t r, int i, float value) {
  buffer[static_cast<int64_t>(i) * pitch + r] = value;
}

HISLAM_FIELD_HOST_DEVICE inline float Get(const float* buffer, int64_t pitch, int64_t r, int i) {
  return buffer[static_cast<int64_t>(i) * pitch + r];
}

// The SDF network's pre-activations and output at point n (the pre-activations also to a.preactivations
// when set).
struct SdfForward {
  float a1[kHidden], a2[kHidden], o[kMaxSdfOutput];
};

HISLAM_FIELD_HOST_DEVICE inline void RunSdf(const Args& a, int64_t n, const float v[3], SdfForward* f) {
  const Mlp& s = a.sdf;
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) f->a1[j] = s.bias[0][j];
  auto add_input = [&](int i, float z) {
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) f->a1[j] += s.weight[0][j * s.input_dim + i] * z;
  };
  ForEachEncodingChannel(a, v, [&](int i, float z, float, int) { add_input(i, z); });
  const float* hash = a.hash_features + n * a.hash_dim;
  HISLAM_FIELD_NO_UNROLL
  for (int m = 0; m < a.hash_dim; ++m) add_input(a.encoding_dim + m, hash[m]);
  float h[kHidden];
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) h[j] = Activate(s, f->a1[j]);
  HiddenLayer(s.weight[1], s.bias[1], h, f->a2);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) h[j] = Activate(s, f->a2[j]);
  OutputLayer(s, h, f->o);
  if (a.preactivations != nullptr) {
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) {
      Put(a.preactivations, a.points, n, j, f->a1[j]);
      Put(a.preactivations, a.points, n, kHidden + j, f->a2[j]);
    }
  }
}

// The colour network's pre-activations and RGB at point n (input [gamma, feature = o_1..]; the
// pre-activations also to a.preactivations when set).
struct ColourForward {
  float c1[kHidden], c2[kHidden], rgb[3];
};

HISLAM_FIELD_HOST_DEVICE inline void RunColour(const Args& a, int64_t n, const float v[3], const float* o,
                                               ColourForward* f) {
  const Mlp& c = a.colour;
  const int e = a.encoding_dim;
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) f->c1[j] = c.bias[0][j];
  ForEachEncodingChannel(a, v, [&](int i, float x, float, int) {
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) f->c1[j] += c.weight[0][j * c.input_dim + i] * x;
  });
  HISLAM_FIELD_UNROLL
  for (int m = 0; m + 1 < kMaxSdfOutput; ++m) {
    if (m < a.feature_dim) {
      HISLAM_FIELD_UNROLL
      for (int j = 0; j < kHidden; ++j) f->c1[j] += c.weight[0][j * c.input_dim + e + m] * o[1 + m];
    }
  }
  // The pre-activations are written as soon as they exist: kept for the end they spilled.
  const bool save = a.preactivations != nullptr;
  float k[kHidden];
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    k[j] = Activate(c, f->c1[j]);
    if (save) Put(a.preactivations, a.points, n, 2 * kHidden + j, f->c1[j]);
  }
  HiddenLayer(c.weight[1], c.bias[1], k, f->c2);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    k[j] = Activate(c, f->c2[j]);
    if (save) Put(a.preactivations, a.points, n, 3 * kHidden + j, f->c2[j]);
  }
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < 3; ++j) {
    float s = c.bias[2][j];
    HISLAM_FIELD_UNROLL
    for (int i = 0; i < kHidden; ++i) s += c.weight[2][j * kHidden + i] * k[i];
    f->rgb[j] = 1.0f / (1.0f + expf(-s));
  }
}

HISLAM_FIELD_HOST_DEVICE inline void LoadPoint(const Args& a, int64_t n, float v[3]) {
  for (int d = 0; d < 3; ++d) v[d] = a.unit_points[3 * n + d] * 2.0f - 1.0f;
}

HISLAM_FIELD_HOST_DEVICE inline void ForwardOne(const Args& a, int64_t n) {
  float v[3];
  LoadPoint(a, n, v);
  const bool inside = a.inside[n];
  SdfForward f;
  RunSdf(a, n, v, &f);
  a.sdf_out[n] = inside ? f.o[0] : a.outside_sdf;
  HISLAM_FIELD_UNROLL
  for (int m = 0; m + 1 < kMaxSdfOutput; ++m) {
    if (m < a.feature_dim) a.feature_out[n * a.feature_dim + m] = f.o[1 + m];
  }
  ColourForward c;
  RunColour(a, n, v, f.o, &c);
  for (int j = 0; j < 3; ++j) a.rgb_out[3 * n + j] = c.rgb[j];
  if (a.gradient_out == nullptr) return;
  float* weights = a.hash_gradient_weights + n * a.hash_dim;
  float* gradient = a.gradient_out + 3 * n;
  if (!inside) {  // the constant outside SDF has no gradient
    for (int m = 0; m < a.hash_dim; ++m) weights[m] = 0.0f;
    for (int d = 0; d < 3; ++d) gradient[d] = 0.0f;
    return;
  }
  const Mlp& s = a.sdf;
  float d2[kHidden], d1[kHidden];
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) d2[j] = ActivationSlope(s, f.a2[j]) * s.weight[2][j];
  HiddenLayerTransposed(s.weight[1], d2, d1);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) d1[j] *= ActivationSlope(s, f.a1[j]);
  // e = W1^T d1 channel by channel: the encoding's part goes into the gradient, the hash part is written.
  auto gradient_weight = [&](int i) {
    float e = 0.0f;
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) e += s.weight[0][j * s.input_dim + i] * d1[j];
    return e;
  };
  float g[3] = {0.0f, 0.0f, 0.0f};
  ForEachEncodingChannel(a, v,
                         [&](int i, float, float slope, int axis) { g[axis] += gradient_weight(i) * slope; });
  HISLAM_FIELD_NO_UNROLL
  for (int m = 0; m < a.hash_dim; ++m) weights[m] = gradient_weight(a.encoding_dim + m) * a.inv_extent;
  for (int d = 0; d < 3; ++d) gradient[d] = g[d] * a.inv_extent;
}

// Backward of the colour network (Eq. (3)): its rows and adjoints, and d loss / d feature (plus the
// feature's own grad_feature) for the SDF network's backward. A pass of its own: with both networks in one
// thread the backward needed all 255 registers and spilled, and ran at a quarter of the forward's occupancy;
// it reads the forward's pre-activations, colour and feature instead of recomputing either network.
HISLAM_FIELD_HOST_DEVICE inline void ColourBackwardOne(const Args& a, int64_t n) {
  float v[3];
  LoadPoint(a, n, v);
  const int e = a.encoding_dim;
  const Mlp& c = a.colour;
  ColourForward cf;
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    cf.c1[j] = Get(a.preactivations, a.points, n, 2 * kHidden + j);
    cf.c2[j] = Get(a.preactivations, a.points, n, 3 * kHidden + j);
  }
  for (int j = 0; j < 3; ++j) cf.rgb[j] = a.saved_rgb[3 * n + j];
  float logit_bar[3];
  for (int j = 0; j < 3; ++j) logit_bar[j] = a.grad_rgb[3 * n + j] * cf.rgb[j] * (1.0f - cf.rgb[j]);
  float c2_bar[kHidden], c1_bar[kHidden];
  HISLAM_FIELD_UNROLL
  for (int i = 0; i < kHidden; ++i) {
    float sum = 0.0f;
    for (int j = 0; j < 3; ++j) sum += c.weight[2][j * kHidden + i] * logit_bar[j];
    c2_bar[i] = sum * ActivationSlope(c, cf.c2[i]);
    Put(a.colour_rows[2], a.colour_pitch, n, i, Activate(c, cf.c2[i]));
  }
  Put(a.colour_rows[2], a.colour_pitch, n, kHidden, 1.0f);
  for (int j = 0; j < 3; ++j) Put(a.colour_adjoints[2], a.colour_pitch, n, j, logit_bar[j]);
  HiddenLayerTransposed(c.weight[1], c2_bar, c1_bar);
  HISLAM_FIELD_UNROLL
  for (int i = 0; i < kHidden; ++i) {
    c1_bar[i] *= ActivationSlope(c, cf.c1[i]);
    Put(a.colour_rows[1], a.colour_pitch, n, i, Activate(c, cf.c1[i]));
    Put(a.colour_adjoints[1], a.colour_pitch, n, i, c2_bar[i]);
    Put(a.colour_adjoints[0], a.colour_pitch, n, i, c1_bar[i]);
  }
  Put(a.colour_rows[1], a.colour_pitch, n, kHidden, 1.0f);
  ForEachEncodingChannel(a, v,
                         [&](int i, float x, float, int) { Put(a.colour_rows[0], a.colour_pitch, n, i, x); });
  HISLAM_FIELD_UNROLL
  for (int m = 0; m + 1 < kMaxSdfOutput; ++m) {
    if (m < a.feature_dim) {
      Put(a.colour_rows[0], a.colour_pitch, n, e + m, a.saved_feature[n * a.feature_dim + m]);
      float sum = a.grad_feature != nullptr ? a.grad_feature[n * a.feature_dim + m] : 0.0f;
      HISLAM_FIELD_UNROLL
      for (int j = 0; j < kHidden; ++j) sum += c.weight[0][j * c.input_dim + e + m] * c1_bar[j];
      a.feature_adjoint[n * a.feature_dim + m] = sum;
    }
  }
  Put(a.colour_rows[0], a.colour_pitch, n, c.input_dim, 1.0f);
}

// Backward of the SDF network after ColourBackwardOne (which wrote feature_adjoint), from the forward's
// pre-activations.
HISLAM_FIELD_HOST_DEVICE inline void SdfBackwardOne(const Args& a, int64_t n) {
  float v[3];
  LoadPoint(a, n, v);
  const bool inside = a.inside[n];
  const int e = a.encoding_dim;
  const int64_t N = a.points;
  const bool tangent = a.grad_gradient != nullptr;  // then rows N + n hold point n's tangent terms
  float a1[kHidden], a2[kHidden];                   // the forward's pre-activations
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    a1[j] = Get(a.preactivations, a.points, n, j);
    a2[j] = Get(a.preactivations, a.points, n, kHidden + j);
  }

  // The primal adjoint of the output.
  const Mlp& s = a.sdf;
  float o_bar[kMaxSdfOutput];
  o_bar[0] = inside ? a.grad_sdf[n] : 0.0f;
  HISLAM_FIELD_UNROLL
  for (int m = 0; m + 1 < kMaxSdfOutput; ++m) {
    o_bar[1 + m] = m < a.feature_dim ? a.feature_adjoint[n * a.feature_dim + m] : 0.0f;
  }
  // Layer-1 rows (the input, and the tangent z' = dz/dx g_bar, zero outside where the SDF is constant)
  // and the tangent's pre-activation a1' = W1 z'.
  const bool active = tangent && inside;
  const float* g_bar = tangent ? a.grad_gradient + 3 * n : nullptr;
  float a1_dot[kHidden];
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) a1_dot[j] = 0.0f;
  auto put_input = [&](int i, float z, float z_dot) {
    Put(a.sdf_rows[0], a.sdf_pitch, n, i, z);
    if (tangent) {
      if (active) {
        HISLAM_FIELD_UNROLL
        for (int j = 0; j < kHidden; ++j) a1_dot[j] += s.weight[0][j * s.input_dim + i] * z_dot;
      }
      Put(a.sdf_rows[0], a.sdf_pitch, N + n, i, z_dot);
    }
  };
  ForEachEncodingChannel(a, v, [&](int i, float z, float slope, int axis) {
    put_input(i, z, active ? slope * g_bar[axis] * a.inv_extent : 0.0f);
  });
  const float* hash = a.hash_features + n * a.hash_dim;
  const float* hash_tangent = a.hash_tangent + n * a.hash_dim;
  HISLAM_FIELD_NO_UNROLL
  for (int m = 0; m < a.hash_dim; ++m) {
    put_input(e + m, hash[m], active ? hash_tangent[m] * a.inv_extent : 0.0f);
  }
  Put(a.sdf_rows[0], a.sdf_pitch, n, s.input_dim, 1.0f);
  if (tangent) Put(a.sdf_rows[0], a.sdf_pitch, N + n, s.input_dim, 0.0f);
  float a2_dot[kHidden];
  {
    float h1_dot[kHidden];
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) {
      h1_dot[j] = ActivationSlope(s, a1[j]) * a1_dot[j];
      if (tangent) Put(a.sdf_rows[1], a.sdf_pitch, N + n, j, h1_dot[j]);
    }
    if (tangent) Put(a.sdf_rows[1], a.sdf_pitch, N + n, kHidden, 0.0f);
    HiddenLayer(s.weight[1], nullptr, h1_dot, a2_dot);
  }
  // Layer 3: primal rows [h2, 1] with o_bar; tangent rows [h2', 0] with e_0.
  HISLAM_FIELD_UNROLL
  for (int i = 0; i < kHidden; ++i) {
    Put(a.sdf_rows[2], a.sdf_pitch, n, i, Activate(s, a2[i]));
    if (tangent)
      Put(a.sdf_rows[2], a.sdf_pitch, N + n, i, active ? ActivationSlope(s, a2[i]) * a2_dot[i] : 0.0f);
  }
  Put(a.sdf_rows[2], a.sdf_pitch, n, kHidden, 1.0f);
  if (tangent) Put(a.sdf_rows[2], a.sdf_pitch, N + n, kHidden, 0.0f);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kMaxSdfOutput; ++j) {
    if (j < s.output_dim) {
      Put(a.sdf_adjoints[2], a.sdf_pitch, n, j, o_bar[j]);
      if (tangent) Put(a.sdf_adjoints[2], a.sdf_pitch, N + n, j, j == 0 && active ? 1.0f : 0.0f);
    }
  }
  // Layer 2.
  float a2_bar[kHidden], d2[kHidden];
  OutputLayerTransposed(s, o_bar, a2_bar);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    const float w3 = s.weight[2][j];
    const float slope = ActivationSlope(s, a2[j]);
    a2_bar[j] = slope * a2_bar[j] + (active ? ActivationCurvature(s, a2[j]) * a2_dot[j] * w3 : 0.0f);
    d2[j] = active ? slope * w3 : 0.0f;
    Put(a.sdf_rows[1], a.sdf_pitch, n, j, Activate(s, a1[j]));
    Put(a.sdf_adjoints[1], a.sdf_pitch, n, j, a2_bar[j]);
    if (tangent) Put(a.sdf_adjoints[1], a.sdf_pitch, N + n, j, d2[j]);
  }
  Put(a.sdf_rows[1], a.sdf_pitch, n, kHidden, 1.0f);
  // Layer 1.
  float a1_bar[kHidden], q1[kHidden];
  HiddenLayerTransposed(s.weight[1], d2, q1);
  HiddenLayerTransposed(s.weight[1], a2_bar, a1_bar);
  HISLAM_FIELD_UNROLL
  for (int j = 0; j < kHidden; ++j) {
    const float slope = ActivationSlope(s, a1[j]);
    a1_bar[j] = slope * a1_bar[j] + (active ? ActivationCurvature(s, a1[j]) * a1_dot[j] * q1[j] : 0.0f);
    Put(a.sdf_adjoints[0], a.sdf_pitch, n, j, a1_bar[j]);
    if (tangent) Put(a.sdf_adjoints[0], a.sdf_pitch, N + n, j, slope * q1[j]);
  }
  // d loss / d hash features (the primal part of the table's gradient).
  float* hash_adjoint = a.hash_adjoint + n * a.hash_dim;
  HISLAM_FIELD_NO_UNROLL
  for (int m = 0; m < a.hash_dim; ++m) {
    float sum = 0.0f;
    HISLAM_FIELD_UNROLL
    for (int j = 0; j < kHidden; ++j) sum += s.weight[0][j * s.input_dim + e + m] * a1_bar[j];
    hash_adjoint[m] = sum;
  }
}

template <Pass kPass>
HISLAM_FIELD_HOST_DEVICE inline void RunOne(const Args& a, int64_t n) {
  if constexpr (kPass == Pass::kForward) {
    ForwardOne(a, n);
  } else if constexpr (kPass == Pass::kColourBackward) {
    ColourBackwardOne(a, n);
  } else {
    SdfBackwardOne(a, n);
  }
}

}  // namespace field_kernels
}  // namespace hislam
