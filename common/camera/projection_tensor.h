// Batched pinhole projection on torch tensors, as DROID-SLAM's dense bundle adjustment uses it: back-project
// a pixel grid with per-pixel inverse depth into homogeneous points, project (transformed) points back to
// pixels, with the Jacobian of the projection.
//
// Device- and dtype-generic: every input must share one device and one floating dtype (float32 or float64),
// and the outputs come on that device in that dtype. All operations are differentiable by autograd.
//
// Shapes: intrinsics are [..., 4] = (fx, fy, cx, cy). Their leading dimensions line up with the LEADING
// dimensions of the data's batch shape (missing trailing ones are inserted), then ordinary broadcasting
// applies; e.g. intrinsics [N, 4] go with pixels [N, H, W, 2] or a grid [H, W, 2] plus inverse depths
// [N, H, W], and intrinsics [4] with anything. Pixel convention as in pinhole_camera.h: (u, v) = (column,
// row), pixel centres at integer coordinates.
//
// Shape, dtype and device mismatches are InvalidArgument errors (torch exceptions are caught here).
#pragma once

#include <torch/types.h>

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"

namespace hislam {

// [height, width, 2] with grid[v][u] = (u, v).
absl::StatusOr<torch::Tensor> PixelGrid(int64_t height, int64_t width, torch::Device device = torch::kCPU,
                                        torch::ScalarType dtype = torch::kFloat32);

// Intrinsics tensor [4] = (fx, fy, cx, cy) of a scalar camera, on the given device and dtype.
torch::Tensor IntrinsicsTensor(const PinholeIntrinsics& intrinsics, torch::Device device = torch::kCPU,
                               torch::ScalarType dtype = torch::kFloat32);

// Bilinear samples of maps [B, C, H, W] at pixel positions points [B, ..., 2] (u, v in the convention above)
// -> [B, C, ...]. Outside the map: zeros (kZeros) or the nearest border value (kBorder). The caller keeps
// shapes, device and dtype consistent (torch checks them; this is a thin wrapper over grid sampling with
// pixel-centre coordinates, which the matchers and the frontend use on their own tensors).
enum class SamplePadding { kZeros, kBorder };
torch::Tensor SampleBilinear(const torch::Tensor& maps, const torch::Tensor& points, SamplePadding padding);

struct BackProjection {
  // [..., 4] = (x, y, 1, inverse_depth) with x = (u - cx) / fx, y = (v - cy) / fy: the point (x, y, 1) / d up
  // to scale, finite also at d = 0 (points at infinity); rigid motions act on it as [R t; 0 1].
  torch::Tensor homogeneous;
  // [..., 3] = (x, y, 1) / inverse_depth (infinite where inverse_depth = 0).
  torch::Tensor points;
};

// pixels [..., 2], inverse_depth [...] (broadcast against the pixels' batch shape), intrinsics [..., 4].
absl::StatusOr<BackProjection> BackProject(const torch::Tensor& pixels, const torch::Tensor& inverse_depth,
                                           const torch::Tensor& intrinsics);

struct ProjectOptions {
  // Points with z <= min_depth are invalid (z of a homogeneous point (X, Y, Z, W) is Z, which is the depth
  // times W). Default: just in front of the camera; DROID-SLAM's BA uses 0.2 on homogeneous points.
  double min_depth = kMinProjectionDepth;
  bool with_jacobian = false;  // also compute d(pixel) / d(point)

  absl::Status Validate() const;
};

struct Projection {
  // [..., 2] = (fx X / Z + cx, fy Y / Z + cy). Where invalid, computed with Z replaced by 1: finite but
  // meaningless, so that NaN/inf never reach later reductions.
  torch::Tensor pixels;
  torch::Tensor valid;  // [...] bool: Z > min_depth
  // [..., 2, 3] for points, [..., 2, 4] for homogeneous points (last column zero: W only scales the point);
  // zero where invalid. Undefined unless ProjectOptions::with_jacobian.
  torch::Tensor jacobian;
};

// points [..., 3] (X, Y, Z) or homogeneous [..., 4] (X, Y, Z, W), intrinsics [..., 4].
absl::StatusOr<Projection> Project(const torch::Tensor& points, const torch::Tensor& intrinsics,
                                   const ProjectOptions& options = ProjectOptions());

// Intrinsics for an image scaled by (scale_x, scale_y) (new size / old size), with the pixel-centre
// convention of ScaleIntrinsics(PinholeIntrinsics, ...) and image_resize.h: fx * s, (cx + 0.5) * s - 0.5.
// DROID's 1/8 feature maps: ScaleIntrinsics(intrinsics, 1.0 / 8, 1.0 / 8), i.e. feature pixel i is centred on
// image position 8 i + 3.5. intrinsics [..., 4]; the result keeps shape, device and dtype.
absl::StatusOr<torch::Tensor> ScaleIntrinsics(const torch::Tensor& intrinsics, double scale_x,
                                              double scale_y);

}  // namespace hislam
