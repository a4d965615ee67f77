// Frequency (positional) encoding gamma(x) of Eq. (2)-(3) (NeRF, Mildenhall et al. 2020), applied to the
// box-normalised coordinates: it gives the SDF and colour networks smooth, low-frequency access to position,
// which fills unobserved gaps (the paper's "scene completion" motivation) where the hash grid has no data.
//
// Input: u in [0, 1]^3 (HashGrid::Normalize's output). The encoding maps v = 2u - 1 in [-1, 1] to
//   [v, sin(2^0 pi v), cos(2^0 pi v), ..., sin(2^(K-1) pi v), cos(2^(K-1) pi v)]   (each term per axis),
// so the lowest frequency has period 2 (the whole box without wrap-around) and the highest period 2 / 2^(K-1)
// of the box's largest extent (K = 6: 1/16 of it, e.g. 0.5 m for an 8 m room; finer detail is the hash
// grid's). Output [N, 3 + 6 K] when the raw input is included. Differentiable (twice) w.r.t. the input.
#pragma once

#include <torch/types.h>

#include <cstdint>

#include "absl/status/status.h"

namespace hislam {

struct PositionalEncodingOptions {
  // Number of frequencies K. Default 6: a small count, as the NeRF-style encodings of the hash-grid SLAM
  // systems use (high frequencies would compete with the hash grid and add noise where there is no data).
  // 0 means only the raw input (if include_input) or nothing.
  int64_t num_frequencies = 6;
  // Prepend the raw (rescaled) coordinates v. Default true.
  bool include_input = true;

  absl::Status Validate() const;
  // Channels of the encoding: 3 * include_input + 6 * num_frequencies.
  int64_t OutputDim() const { return (include_input ? 3 : 0) + 6 * num_frequencies; }
};

// unit_points: [N, 3] in [0, 1] (float). Returns [N, OutputDim()] in the points' dtype and device.
torch::Tensor PositionalEncode(const PositionalEncodingOptions& options, const torch::Tensor& unit_points);

}  // namespace hislam
