#include "common/tracking/reprojection.h"

#include "absl/strings/str_cat.h"
#include "common/camera/projection_tensor.h"
#include "common/core/status_macros.h"
#include "common/geometry/lie_tensor.h"
#include "common/tracking/dense_ba_kernels.h"

namespace hislam {

absl::StatusOr<torch::Tensor> ReprojectEdges(const torch::Tensor& poses, const torch::Tensor& disps,
                                             const torch::Tensor& intrinsics8, const torch::Tensor& ii,
                                             const torch::Tensor& jj, bool use_kernel) {
  if (use_kernel && DenseBaKernelsApply(disps) && poses.scalar_type() == torch::kFloat32 &&
      intrinsics8.scalar_type() == torch::kFloat32 && poses.device() == disps.device() &&
      intrinsics8.device() == disps.device() && ii.device() == disps.device() &&
      jj.device() == disps.device() && ii.scalar_type() == torch::kInt64 &&
      jj.scalar_type() == torch::kInt64 && poses.dim() == 2 && disps.dim() == 3 && intrinsics8.numel() == 4) {
    try {
      return ReprojectOnCuda(poses, disps, intrinsics8, ii, jj);
    } catch (const c10::Error& error) {
      return absl::InternalError(absl::StrCat("ReprojectEdges: ", error.what_without_backtrace()));
    }
  }
  const int64_t e = ii.size(0), h = disps.size(1), w = disps.size(2);
  ASSIGN_OR_RETURN(torch::Tensor grid, PixelGrid(h, w, disps.device(), disps.scalar_type()));
  const torch::Tensor pixels = grid.unsqueeze(0).expand({e, h, w, 2});
  ASSIGN_OR_RETURN(BackProjection bp, BackProject(pixels, disps.index_select(0, ii), intrinsics8));
  const torch::Tensor t_ji =
      lie::Se3Compose(poses.index_select(0, jj), lie::Se3Inverse(poses.index_select(0, ii)));
  const torch::Tensor rotation = lie::So3ToMatrix(t_ji.narrow(-1, 3, 4));  // [E, 3, 3]
  const torch::Tensor x = bp.homogeneous.narrow(-1, 0, 3).reshape({e, h * w, 3, 1});
  const torch::Tensor d = bp.homogeneous.narrow(-1, 3, 1).reshape({e, h * w, 1});
  // Homogeneous motion of (X, d): Y = R X + t d (finite also for d -> 0).
  const torch::Tensor y =
      torch::matmul(rotation.unsqueeze(1), x).squeeze(-1) + t_ji.narrow(-1, 0, 3).unsqueeze(1) * d;
  ProjectOptions project_options;
  project_options.min_depth = 1e-3;
  ASSIGN_OR_RETURN(Projection projection, Project(y.reshape({e, h, w, 3}), intrinsics8, project_options));
  const torch::Tensor ok = projection.valid.unsqueeze(-1) & torch::isfinite(projection.pixels);
  return torch::where(ok, projection.pixels, pixels);
}

}  // namespace hislam
