#include "common/mapping/positional_encoding.h"

#include <ATen/ATen.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace hislam {

absl::Status PositionalEncodingOptions::Validate() const {
  // 2^(K-1) pi must stay representable with useful precision in float32.
  if (num_frequencies < 0 || num_frequencies > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("PositionalEncodingOptions.num_frequencies must be in [0, 16], got ", num_frequencies));
  }
  return absl::OkStatus();
}

torch::Tensor PositionalEncode(const PositionalEncodingOptions& options, const torch::Tensor& unit_points) {
  TORCH_CHECK(unit_points.dim() == 2 && unit_points.size(1) == 3, "PositionalEncode: points must be [N, 3]");
  const torch::Tensor v = unit_points * 2.0 - 1.0;
  std::vector<torch::Tensor> parts;
  if (options.include_input) parts.push_back(v);
  if (options.num_frequencies > 0) {
    // All frequencies in one op: [N, K, 3] arguments, then sin and cos interleaved per frequency.
    // Frequencies 2^k pi made on the points' device (no host-to-device copy per call).
    const torch::Tensor f = at::exp2(at::arange(options.num_frequencies, v.options())) * M_PI;
    const torch::Tensor arg = v.unsqueeze(1) * f.view({1, -1, 1});  // [N, K, 3]
    parts.push_back(
        at::stack({at::sin(arg), at::cos(arg)}, 2).reshape({v.size(0), 6 * options.num_frequencies}));
  }
  if (parts.empty()) return at::zeros({v.size(0), 0}, v.options());
  return parts.size() == 1 ? parts[0] : at::cat(parts, 1);
}

}  // namespace hislam
