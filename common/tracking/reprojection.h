// The current reprojection of every edge's source pixels, the `coords` a dense matcher searches around
// (dense_matcher.h) and the frontend, the trajectory filler and the loop verification share.
#pragma once

#include <torch/types.h>

#include "absl/status/statusor.h"

namespace hislam {

// Pi(T_ji * Pi^-1(p, d_i(p))) for every 1/8 pixel p of i, [E, h, w, 2], with poses [N, 7] camera_from_world,
// disps [N, h, w] inverse depths, intrinsics8 [4] of the 1/8 grid and ii, jj [E] int64. Points that are not
// in front of camera j keep their own pixel (identity), so that the matcher searches somewhere sensible.
// float32 tensors on a CUDA device in a CUDA build take one fused kernel (dense_ba_kernels.h) instead of
// about 150 small tensor ops, unless use_kernel is false (the tensor code is the reference); ii and jj must
// then index poses (the kernel cannot check without waiting for the device; the callers build them).
absl::StatusOr<torch::Tensor> ReprojectEdges(const torch::Tensor& poses, const torch::Tensor& disps,
                                             const torch::Tensor& intrinsics8, const torch::Tensor& ii,
                                             const torch::Tensor& jj, bool use_kernel = true);

}  // namespace hislam
