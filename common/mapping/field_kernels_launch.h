// Plain-C++ interface of the fused neural-field kernels (field_kernels.cu): no torch and no CUDA types, so
// the kernels compile with nvcc alone. One thread per point evaluates everything of NeuralField::Query after
// the hash-grid encoding: the positional encoding, the SDF network of Eq. (2) with the analytic SDF gradient
// w.r.t. the point, and the colour network of Eq. (3); the backward pass forms, per point, the rows whose
// products give every weight gradient (the caller sums them per layer: LaunchOuterProductSum), including the
// double-backward rows of the normal loss. Arrays are contiguous float32 on the device; "stream" is a
// cudaStream_t.
#pragma once

#include <cstdint>
#include <string>

namespace hislam {
namespace field_kernels {

inline constexpr int kHidden = 32;        // units per hidden layer (both networks have two)
inline constexpr int kMaxInput = 128;     // SDF-network inputs: encoding + hash features
inline constexpr int kMaxEncoding = 99;   // positional-encoding channels (3 + 6 * 16)
// 1 + geometric feature (paper: 1 + 15). Per-thread vectors of this size live in registers, so it is kept
// at what the paper needs; larger networks take the tensor code.
inline constexpr int kMaxSdfOutput = 16;

enum class Activation : int { kRelu, kSoftplus };

// One network: input -> kHidden -> kHidden -> output, weights in torch's [out, in] layout.
struct Mlp {
  int input_dim = 0;
  int output_dim = 0;
  Activation activation = Activation::kRelu;
  float beta = 1.0f;  // softplus(x) = log(1 + exp(beta x)) / beta, the identity where beta x > 20 (as torch)
  const float* weight[3] = {};
  const float* bias[3] = {};
};

struct Args {
  int64_t points = 0;  // N
  // Positional encoding (positional_encoding.cc): [2u - 1 if include_input, then per frequency k the sines
  // of the three axes, then their cosines], encoding_dim channels.
  int num_frequencies = 0;
  bool include_input = true;
  int encoding_dim = 0;
  int hash_dim = 0;         // L * F
  int feature_dim = 0;      // h of Eq. (2)
  float inv_extent = 1.0f;  // d u / d x (HashGrid::Normalize scales every axis by 1 / max extent)
  float outside_sdf = 0.1f;
  Mlp sdf, colour;
  const float* unit_points = nullptr;    // [N, 3] u, clamped into the box
  const bool* inside = nullptr;          // [N]
  const float* hash_features = nullptr;  // [N, hash_dim]
  // Forward outputs. gradient_out [N, 3] and hash_gradient_weights [N, hash_dim] only when the SDF gradient
  // is wanted: the kernel writes the encoding's part of d sdf / d x and the weights of the hash part
  // (d sdf / d hash features times inv_extent, zero outside), which the hash grid's point-gradient pass
  // then adds.
  float* sdf_out = nullptr;      // [N]
  float* feature_out = nullptr;  // [N, feature_dim]
  float* rgb_out = nullptr;      // [N, 3]
  float* gradient_out = nullptr;
  float* hash_gradient_weights = nullptr;
  // [4 * kHidden, N] (point-minor): the pre-activations a1, a2 of the SDF network and c1, c2 of the colour
  // network. The forward writes them when not null; the backward passes read them instead of recomputing
  // both networks (which was a third of their arithmetic).
  float* preactivations = nullptr;
  // Backward inputs: d loss / d outputs (grad_feature and grad_gradient may be null: zero), and, with
  // grad_gradient, hash_tangent [N, hash_dim] = d hash features / d u . grad_gradient (the hash grid's
  // point-gradient-backward pass).
  const float* grad_sdf = nullptr;
  const float* grad_feature = nullptr;
  const float* grad_rgb = nullptr;
  const float* grad_gradient = nullptr;
  const float* hash_tangent = nullptr;
  const float* saved_feature = nullptr;  // the forward's feature_out (the colour network's input)
  const float* saved_rgb = nullptr;      // the forward's rgb_out
  // d loss / d feature [N, feature_dim] through the colour network plus grad_feature: the colour backward
  // writes it, the SDF backward reads it.
  float* feature_adjoint = nullptr;
  // Backward outputs. Per layer i, rows [in_i + 1, R] (per point the layer's input and a 1 for the bias)
  // and adjoints [out_i, R] (d loss / d the layer's pre-activation), so that adjoints rows^T = [d W_i, d
  // b_i]; stored point-minor so that a warp's writes are contiguous. The SDF network has R = 2N when
  // grad_gradient is given: rows N..2N-1 are the double-backward terms of the normal loss (tangent inputs
  // with a 0 bias column). The colour network has R = N.
  float* sdf_rows[3] = {};
  float* sdf_adjoints[3] = {};
  float* colour_rows[3] = {};
  float* colour_adjoints[3] = {};
  // Distance between the buffers' rows (>= R; a multiple of 4 keeps every row 16-byte aligned for
  // LaunchOuterProductSum).
  int64_t sdf_pitch = 0;
  int64_t colour_pitch = 0;
  float* hash_adjoint = nullptr;  // [N, hash_dim] d loss / d hash features (for the table scatter)
};

// The backward is two passes, the colour network's and then the SDF network's (they share only
// feature_adjoint).
enum class Pass : int { kForward, kColourBackward, kSdfBackward };

// Launches a pass on the stream; an empty string on success, else CUDA's error message.
std::string LaunchPass(Pass pass, const Args& args, void* stream);

// A layer's weight gradient from the backward's rows: result += sum over rows r of adjoints[:, r] rows[:,
// r]^T
// ([out, in]; the caller zeroes it), in chunks of kOuterProductChunk rows whose sums are added with atomics
// (so the order of the additions, and the last bits, vary from run to run, as in the table scatter). Why
// not one GEMM: with out <= 32, in <= 129 and 10^5 rows a GEMM has one or two output tiles and a long K, and
// cuBLAS took longer over the six layers than the SDF backward kernel.
inline constexpr int kOuterProductChunk = 256;
inline constexpr int kOuterProductMaxOut = kHidden;
inline constexpr int kOuterProductMaxIn = kMaxInput + 1;

struct OuterProductArgs {
  const float* adjoints = nullptr;  // [out, count], rows adjoint_pitch apart
  const float* rows = nullptr;      // [in, count], rows row_pitch apart
  // Multiples of 4, and both arrays 16-byte aligned: every row starts 16-byte aligned.
  int64_t adjoint_pitch = 0;
  int64_t row_pitch = 0;
  int out = 0;                      // <= kOuterProductMaxOut
  int in = 0;                       // <= kOuterProductMaxIn
  int64_t count = 0;
  float* result = nullptr;  // [out, in]
};

std::string LaunchOuterProductSum(const OuterProductArgs& args, void* stream);

}  // namespace field_kernels
}  // namespace hislam
