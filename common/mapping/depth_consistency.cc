#include "common/mapping/depth_consistency.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "absl/strings/str_cat.h"
#include "common/camera/projection_tensor.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// Pairs per keyframe are 2 x radius, each a full [h, w] projection: beyond this the check costs more than the
// mapping it protects.
constexpr int kMaxNeighbourRadius = 16;

}  // namespace

absl::Status DepthConsistencyOptions::Validate() const {
  if (neighbour_radius < 1 || neighbour_radius > kMaxNeighbourRadius) {
    return absl::InvalidArgumentError(absl::StrCat("DepthConsistencyOptions.neighbour_radius must be in [1, ",
                                                   kMaxNeighbourRadius, "], got ", neighbour_radius));
  }
  if (!(max_relative_difference > 0.0) || !std::isfinite(max_relative_difference)) {
    return absl::InvalidArgumentError(
        absl::StrCat("DepthConsistencyOptions.max_relative_difference must be finite and > 0, got ",
                     max_relative_difference));
  }
  if (min_consistent_views < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DepthConsistencyOptions.min_consistent_views must be >= 0, got ", min_consistent_views));
  }
  return absl::OkStatus();
}

namespace {

absl::StatusOr<torch::Tensor> CountConsistentViewsImpl(const std::vector<Se3d>& world_from_camera,
                                                       const torch::Tensor& depths,
                                                       const PinholeIntrinsics& intrinsics,
                                                       const DepthConsistencyOptions& options) {
  const int64_t n = static_cast<int64_t>(world_from_camera.size());
  if (!depths.defined() || depths.dim() != 3 || depths.size(0) != n || !depths.is_floating_point()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "CountConsistentViews: depths must be a floating [N, h, w] tensor with N = ", n, " poses"));
  }
  const int64_t h = depths.size(1), w = depths.size(2);
  const torch::TensorOptions floats = torch::TensorOptions().dtype(torch::kFloat32).device(depths.device());
  const torch::Tensor depth =
      torch::nan_to_num(depths.to(torch::kFloat32), 0.0, 0.0, 0.0).clamp_min(0.0);  // invalid -> 0
  torch::Tensor counts = torch::zeros({n, h, w}, floats.dtype(torch::kInt64));
  if (n < 2 || h == 0 || w == 0) return counts;

  // Every ordered pair (i, j) with 0 < |i - j| <= radius.
  std::vector<int64_t> ii, jj;
  std::vector<float> motions;  // camera j from camera i, row-major 3x4
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t j = std::max<int64_t>(0, i - options.neighbour_radius);
         j <= std::min<int64_t>(n - 1, i + options.neighbour_radius); ++j) {
      if (j == i) continue;
      ii.push_back(i);
      jj.push_back(j);
      const Eigen::Matrix4d m = (world_from_camera[j].Inverse() * world_from_camera[i]).Matrix();
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) motions.push_back(static_cast<float>(m(r, c)));
    }
  }
  const int64_t e = static_cast<int64_t>(ii.size());
  const auto longs = torch::TensorOptions().dtype(torch::kInt64);
  const torch::Tensor index_i = torch::tensor(ii, longs).to(depths.device());
  const torch::Tensor index_j = torch::tensor(jj, longs).to(depths.device());
  const torch::Tensor j_from_i = torch::tensor(motions).reshape({e, 3, 4}).to(depths.device());

  ASSIGN_OR_RETURN(torch::Tensor grid, PixelGrid(h, w, depths.device(), torch::kFloat32));
  const torch::Tensor k = IntrinsicsTensor(intrinsics, depths.device(), torch::kFloat32);
  const torch::Tensor depth_i = depth.index_select(0, index_i);  // [E, h, w]
  // Points of camera i: the pixel's ray (x, y, 1) = ((u - cx) / fx, (v - cy) / fy, 1) times the depth.
  ASSIGN_OR_RETURN(BackProjection back_projection, BackProject(grid, torch::ones({h, w}, floats), k));
  const torch::Tensor rays = back_projection.homogeneous.narrow(-1, 0, 3);  // [h, w, 3]
  const torch::Tensor points = rays.unsqueeze(0) * depth_i.unsqueeze(-1);  // [E, h, w, 3]
  const torch::Tensor rotation = j_from_i.narrow(2, 0, 3), translation = j_from_i.select(2, 3);
  const torch::Tensor in_j =
      torch::matmul(points.reshape({e, h * w, 3}), rotation.transpose(1, 2)) + translation.unsqueeze(1);
  ASSIGN_OR_RETURN(Projection projection, Project(in_j.reshape({e, h, w, 3}), k));
  const torch::Tensor z_j = in_j.select(-1, 2).reshape({e, h, w});
  const torch::Tensor depth_j = depth.index_select(0, index_j).unsqueeze(1);  // [E, 1, h, w]
  const torch::Tensor sampled =
      SampleBilinear(depth_j, projection.pixels, SamplePadding::kZeros).squeeze(1);  // [E, h, w]
  // Every tap with weight must be a valid depth of j (so no blend across a hole, an edge of the valid
  // region or the image border): the bilinear weight of the valid taps is then 1.
  const torch::Tensor valid_weight =
      SampleBilinear((depth_j > 0).to(torch::kFloat32), projection.pixels, SamplePadding::kZeros).squeeze(1);
  const torch::Tensor agrees = projection.valid & (depth_i > 0) & (valid_weight > 1.0 - 1e-4) &
                               ((sampled - z_j).abs() <= options.max_relative_difference * z_j);

  counts.index_add_(0, index_i, agrees.to(torch::kInt64));
  return counts;
}

}  // namespace

absl::StatusOr<torch::Tensor> CountConsistentViews(const std::vector<Se3d>& world_from_camera,
                                                   const torch::Tensor& depths,
                                                   const PinholeIntrinsics& intrinsics,
                                                   const DepthConsistencyOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  try {
    return CountConsistentViewsImpl(world_from_camera, depths, intrinsics, options);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("CountConsistentViews: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<torch::Tensor> ConsistentDepthMask(const std::vector<Se3d>& world_from_camera,
                                                  const torch::Tensor& depths,
                                                  const PinholeIntrinsics& intrinsics,
                                                  const DepthConsistencyOptions& options) {
  ASSIGN_OR_RETURN(torch::Tensor counts,
                   CountConsistentViews(world_from_camera, depths, intrinsics, options));
  const int64_t n = counts.size(0);
  // Views needed per keyframe: min_consistent_views, capped at the neighbours it has.
  std::vector<int64_t> needed(n);
  for (int64_t i = 0; i < n; ++i) {
    const int64_t neighbours = std::min<int64_t>(n - 1, i + options.neighbour_radius) -
                               std::max<int64_t>(0, i - options.neighbour_radius);
    needed[i] = std::min<int64_t>(options.min_consistent_views, neighbours);
  }
  const torch::Tensor required =
      torch::tensor(needed, torch::TensorOptions().dtype(torch::kInt64)).to(counts.device()).view({n, 1, 1});
  const torch::Tensor valid = torch::isfinite(depths) & (depths > 0);
  return valid & (counts >= required);
}

}  // namespace hislam
