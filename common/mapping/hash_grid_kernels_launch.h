// Plain-C++ interface of the hash-grid encoding's CUDA kernels (hash_grid_kernels.cu): no torch and no CUDA
// types, so the kernels compile with nvcc alone. Arrays are contiguous float32 on the device; "stream" is a
// cudaStream_t. The per-level constants are passed by value (at most kMaxLevels levels).
#pragma once

#include <cstdint>
#include <string>

namespace hislam {
namespace hash_grid_kernels {

inline constexpr int kMaxLevels = 32;

// How level l indexes its table rows (HashGridEncode's CornerMajorCorners, hash_grid.cc): lattice vertices
// of a dense level take row x + side (y + side z); any other vertex is hashed to
// hash_offset + ((x * 1) xor (y * 2654435761) xor (z * 805459861)) & hash_mask.
struct Levels {
  int count = 0;
  int64_t resolution[kMaxLevels] = {};  // N_l
  int64_t side[kMaxLevels] = {};        // N_l + 1
  bool dense[kMaxLevels] = {};          // (N_l + 1)^3 <= T
  int64_t hash_offset[kMaxLevels] = {};
  int64_t hash_mask[kMaxLevels] = {};
};

struct Args {
  Levels levels;
  int64_t points = 0;                  // N
  int64_t rows = 0;                    // T, a power of two
  int features = 0;                    // F, at most 8
  const float* unit_points = nullptr;  // [N, 3]
  const float* table = nullptr;        // [L, T, F]
  // Encode: out [N, L * F]. TableGradient: grad_features [N, L * F] in, grad_table [L, T, F] accumulated.
  // PointGradient: grad_features in, grad_points [N, 3] out (= d <grad_features, features> / d points).
  // PointGradientBackward: grad_features and the incoming v = d loss / d grad_points [N, 3]; accumulates
  // d loss / d grad_features into out_grad_features, d loss / d table into grad_table and d loss / d points
  // into grad_points (each only when not null).
  float* features_out = nullptr;
  const float* grad_features = nullptr;
  float* grad_table = nullptr;
  float* grad_points = nullptr;
  const float* grad_of_grad_points = nullptr;  // v
  float* out_grad_features = nullptr;
  // CombinedTableGradient: grad_table += sum over corners of (w_c grad_features + (d w_c / d u . v)
  // tangent_weights), the primal and the double-backward scatter of a fused caller in one pass (v =
  // grad_of_grad_points; tangent_weights [N, L * F] may be null, then only the primal part).
  const float* tangent_weights = nullptr;
};

// The passes over all (point, level) pairs. Encode: features_out [N, L * F]. TableGradient: grad_features
// in, grad_table accumulated. PointGradient: grad_features in, grad_points accumulated.
// PointGradientBackward, CombinedTableGradient: see Args.
enum class Pass : int {
  kEncode,
  kTableGradient,
  kPointGradient,
  kPointGradientBackward,
  kCombinedTableGradient
};

// Launches a pass on the stream; an empty string on success, else CUDA's error message. The gradients are
// accumulated with atomics: grad_table and grad_points must be zeroed by the caller (out_grad_features is
// written, not accumulated).
std::string LaunchPass(Pass pass, const Args& args, void* stream);

}  // namespace hash_grid_kernels
}  // namespace hislam
