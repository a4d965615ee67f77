#include "common/camera/projection_tensor.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

absl::Status CheckFloatingTensor(const torch::Tensor& tensor, const char* name, const char* function) {
  if (!tensor.defined()) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": ", name, " is an undefined tensor"));
  }
  if (tensor.scalar_type() != torch::kFloat32 && tensor.scalar_type() != torch::kFloat64) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": ", name, " must be float32 or float64, got ",
                                                   std::string(c10::toString(tensor.scalar_type()))));
  }
  return absl::OkStatus();
}

absl::Status CheckLastDim(const torch::Tensor& tensor, std::vector<int64_t> allowed, const char* name,
                          const char* function) {
  if (tensor.dim() < 1 || std::find(allowed.begin(), allowed.end(), tensor.size(-1)) == allowed.end()) {
    std::string expected;
    for (size_t i = 0; i < allowed.size(); ++i) absl::StrAppend(&expected, i == 0 ? "" : " or ", allowed[i]);
    return absl::InvalidArgumentError(absl::StrCat(function, ": ", name, " must have shape [..., ", expected,
                                                   "], got ", std::string(c10::str(tensor.sizes()))));
  }
  return absl::OkStatus();
}

// Same device and dtype as `reference` (no silent copies or casts inside the BA loop).
absl::Status CheckMatches(const torch::Tensor& tensor, const torch::Tensor& reference, const char* name,
                          const char* reference_name, const char* function) {
  if (tensor.device() != reference.device() || tensor.scalar_type() != reference.scalar_type()) {
    return absl::InvalidArgumentError(absl::StrCat(
        function, ": ", name, " (", tensor.device().str(), ", ",
        std::string(c10::toString(tensor.scalar_type())), ") must match ", reference_name, " (",
        reference.device().str(), ", ", std::string(c10::toString(reference.scalar_type())), ")"));
  }
  return absl::OkStatus();
}

// Views intrinsics [B..., 4] as [B..., 1, ..., 1, 4] with batch_rank batch dimensions, so that their batch
// dimensions line up with the leading dimensions of the data.
absl::StatusOr<torch::Tensor> AlignIntrinsics(const torch::Tensor& intrinsics, int64_t batch_rank,
                                              const char* function) {
  const int64_t intrinsics_rank = intrinsics.dim() - 1;
  if (intrinsics_rank > batch_rank) {
    return absl::InvalidArgumentError(
        absl::StrCat(function, ": intrinsics ", std::string(c10::str(intrinsics.sizes())),
                     " have more batch dimensions than the data (", batch_rank, ")"));
  }
  std::vector<int64_t> shape(intrinsics.sizes().begin(), intrinsics.sizes().end() - 1);
  shape.resize(batch_rank, 1);
  shape.push_back(4);
  return intrinsics.reshape(shape);
}

absl::Status TorchError(const char* function, const c10::Error& error) {
  return absl::InvalidArgumentError(absl::StrCat(function, ": ", error.what_without_backtrace()));
}

}  // namespace

torch::Tensor SampleBilinear(const torch::Tensor& maps, const torch::Tensor& points, SamplePadding padding) {
  // grid_sample's normalised coordinates with align_corners: -1 and 1 are the centres of the edge pixels.
  const double sx = 2.0 / static_cast<double>(std::max<int64_t>(maps.size(3) - 1, 1));
  const double sy = 2.0 / static_cast<double>(std::max<int64_t>(maps.size(2) - 1, 1));
  const int64_t batch = points.size(0);
  const torch::Tensor flat = points.reshape({batch, -1, 1, 2});
  const torch::Tensor grid = torch::stack({flat.select(-1, 0) * sx - 1.0, flat.select(-1, 1) * sy - 1.0}, -1);
  const torch::Tensor samples =
      at::grid_sampler(maps, grid, /*bilinear*/ 0, padding == SamplePadding::kBorder ? 1 : 0,
                       /*align_corners=*/true);  // [B, C, M, 1]
  std::vector<int64_t> shape = {batch, maps.size(1)};
  for (int64_t d = 1; d + 1 < points.dim(); ++d) shape.push_back(points.size(d));
  return samples.reshape(shape);
}

absl::StatusOr<torch::Tensor> PixelGrid(int64_t height, int64_t width, torch::Device device,
                                        torch::ScalarType dtype) {
  if (height <= 0 || width <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("PixelGrid: size must be positive, got ", height, "x", width));
  }
  if (dtype != torch::kFloat32 && dtype != torch::kFloat64) {
    return absl::InvalidArgumentError("PixelGrid: dtype must be float32 or float64");
  }
  try {
    const auto options = torch::TensorOptions().device(device).dtype(dtype);
    const torch::Tensor u = torch::arange(width, options).view({1, width}).expand({height, width});
    const torch::Tensor v = torch::arange(height, options).view({height, 1}).expand({height, width});
    return torch::stack({u, v}, -1);
  } catch (const c10::Error& error) {
    return TorchError("PixelGrid", error);
  }
}

torch::Tensor IntrinsicsTensor(const PinholeIntrinsics& intrinsics, torch::Device device,
                               torch::ScalarType dtype) {
  return torch::tensor({intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy},
                       torch::TensorOptions().dtype(torch::kFloat64))
      .to(device, dtype);
}

absl::StatusOr<BackProjection> BackProject(const torch::Tensor& pixels, const torch::Tensor& inverse_depth,
                                           const torch::Tensor& intrinsics) {
  constexpr const char* kFunction = "BackProject";
  RETURN_IF_ERROR(CheckFloatingTensor(pixels, "pixels", kFunction));
  RETURN_IF_ERROR(CheckLastDim(pixels, {2}, "pixels", kFunction));
  RETURN_IF_ERROR(CheckFloatingTensor(inverse_depth, "inverse_depth", kFunction));
  RETURN_IF_ERROR(CheckMatches(inverse_depth, pixels, "inverse_depth", "pixels", kFunction));
  RETURN_IF_ERROR(CheckFloatingTensor(intrinsics, "intrinsics", kFunction));
  RETURN_IF_ERROR(CheckLastDim(intrinsics, {4}, "intrinsics", kFunction));
  RETURN_IF_ERROR(CheckMatches(intrinsics, pixels, "intrinsics", "pixels", kFunction));
  const int64_t batch_rank = std::max<int64_t>(pixels.dim() - 1, inverse_depth.dim());
  ASSIGN_OR_RETURN(const torch::Tensor k, AlignIntrinsics(intrinsics, batch_rank, kFunction));
  try {
    const torch::Tensor x = (pixels.select(-1, 0) - k.select(-1, 2)) / k.select(-1, 0);
    const torch::Tensor y = (pixels.select(-1, 1) - k.select(-1, 3)) / k.select(-1, 1);
    const std::vector<torch::Tensor> b = torch::broadcast_tensors({x, y, inverse_depth});
    const torch::Tensor ones = torch::ones_like(b[0]);
    BackProjection result;
    result.homogeneous = torch::stack({b[0], b[1], ones, b[2]}, -1);
    result.points = torch::stack({b[0], b[1], ones}, -1) / b[2].unsqueeze(-1);
    return result;
  } catch (const c10::Error& error) {
    return TorchError(kFunction, error);
  }
}

absl::Status ProjectOptions::Validate() const {
  if (!std::isfinite(min_depth)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ProjectOptions: min_depth must be finite, got ", min_depth));
  }
  return absl::OkStatus();
}

absl::StatusOr<Projection> Project(const torch::Tensor& points, const torch::Tensor& intrinsics,
                                   const ProjectOptions& options) {
  constexpr const char* kFunction = "Project";
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(CheckFloatingTensor(points, "points", kFunction));
  RETURN_IF_ERROR(CheckLastDim(points, {3, 4}, "points", kFunction));
  RETURN_IF_ERROR(CheckFloatingTensor(intrinsics, "intrinsics", kFunction));
  RETURN_IF_ERROR(CheckLastDim(intrinsics, {4}, "intrinsics", kFunction));
  RETURN_IF_ERROR(CheckMatches(intrinsics, points, "intrinsics", "points", kFunction));
  ASSIGN_OR_RETURN(const torch::Tensor k, AlignIntrinsics(intrinsics, points.dim() - 1, kFunction));
  try {
    const torch::Tensor fx = k.select(-1, 0);
    const torch::Tensor fy = k.select(-1, 1);
    const torch::Tensor px = points.select(-1, 0);
    const torch::Tensor py = points.select(-1, 1);
    const torch::Tensor pz = points.select(-1, 2);
    const torch::Tensor valid = pz > options.min_depth;
    // Invalid depths are replaced before dividing so no inf/NaN appears, also not in autograd's backward.
    const torch::Tensor inverse_z = 1.0 / torch::where(valid, pz, torch::ones_like(pz));
    const torch::Tensor u = fx * px * inverse_z + k.select(-1, 2);
    const torch::Tensor v = fy * py * inverse_z + k.select(-1, 3);
    Projection result;
    result.pixels = torch::stack(torch::broadcast_tensors({u, v}), -1);
    result.valid = valid.expand(result.pixels.sizes().slice(0, result.pixels.dim() - 1));
    if (options.with_jacobian) {
      const torch::Tensor mask = result.valid.to(points.scalar_type());
      const torch::Tensor du_dx = fx * inverse_z * mask;
      const torch::Tensor dv_dy = fy * inverse_z * mask;
      const torch::Tensor du_dz = -du_dx * px * inverse_z;
      const torch::Tensor dv_dz = -dv_dy * py * inverse_z;
      const std::vector<torch::Tensor> j = torch::broadcast_tensors({du_dx, dv_dy, du_dz, dv_dz});
      const torch::Tensor zero = torch::zeros_like(j[0]);
      std::vector<torch::Tensor> row_u = {j[0], zero, j[2]};
      std::vector<torch::Tensor> row_v = {zero, j[1], j[3]};
      if (points.size(-1) == 4) {
        row_u.push_back(zero);
        row_v.push_back(zero);
      }
      result.jacobian = torch::stack({torch::stack(row_u, -1), torch::stack(row_v, -1)}, -2);
    }
    return result;
  } catch (const c10::Error& error) {
    return TorchError(kFunction, error);
  }
}

absl::StatusOr<torch::Tensor> ScaleIntrinsics(const torch::Tensor& intrinsics, double scale_x,
                                              double scale_y) {
  constexpr const char* kFunction = "ScaleIntrinsics";
  RETURN_IF_ERROR(CheckFloatingTensor(intrinsics, "intrinsics", kFunction));
  RETURN_IF_ERROR(CheckLastDim(intrinsics, {4}, "intrinsics", kFunction));
  if (!(std::isfinite(scale_x) && scale_x > 0.0 && std::isfinite(scale_y) && scale_y > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(kFunction, ": scales must be finite and > 0, got ", scale_x, " and ", scale_y));
  }
  try {
    const auto double_options = torch::TensorOptions().dtype(torch::kFloat64);
    const torch::Tensor multiplier =
        torch::tensor({scale_x, scale_y, scale_x, scale_y}, double_options).to(intrinsics.options());
    // Same edge-fixed pixel-centre mapping as the scalar ScaleIntrinsics: (c + 0.5) * s - 0.5.
    const torch::Tensor offset =
        torch::tensor({0.0, 0.0, 0.5 * scale_x - 0.5, 0.5 * scale_y - 0.5}, double_options)
            .to(intrinsics.options());
    return intrinsics * multiplier + offset;
  } catch (const c10::Error& error) {
    return TorchError(kFunction, error);
  }
}

}  // namespace hislam
