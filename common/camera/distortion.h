// Radial-tangential (OpenCV "plumb bob") lens distortion of normalised image coordinates, its iterative
// inverse, and undistortion of whole images through a precomputed remap table.
//
// Distortion acts on normalised coordinates (x / z, y / z), so the same coefficients stay valid when the
// image is resized or cropped (only the intrinsics change).
#pragma once

#include <Eigen/Core>
#include <limits>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"

namespace hislam {

// Applies the distortion model of RadialTangentialDistortion to an undistorted normalised point. When
// jacobian is not null it receives d(distorted) / d(undistorted).
Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted, const RadialTangentialDistortion& distortion,
                        Eigen::Matrix2d* jacobian = nullptr);

// Largest radius r (normalised units) up to which the radial part r * (1 + k1 r^2 + k2 r^4 + k3 r^6) is
// strictly increasing, searched up to kMaxSearchedRadius (returned when no turning point comes before).
// Beyond it the polynomial folds back, points have several preimages, and the model no longer describes a
// real lens; undistortion maps mark such points as having no source.
inline constexpr double kMaxSearchedDistortionRadius = 10.0;
double MonotonicDistortionRadius(const RadialTangentialDistortion& distortion);

struct UndistortOptions {
  int max_iterations =
      20;  // Newton steps before giving up (each also tries halved steps when one overshoots)
  double tolerance = 1e-12;  // converged when |Distort(x) - distorted| <= tolerance (normalised units)

  absl::Status Validate() const;
};

struct UndistortResult {
  Eigen::Vector2d undistorted =
      Eigen::Vector2d::Zero();  // normalised coordinates; the last iterate if !converged
  bool converged = false;
  int iterations = 0;                                         // Newton steps taken
  double residual = std::numeric_limits<double>::infinity();  // |Distort(undistorted) - distorted|
};

// Inverts Distort by Newton's method on Distort(x) = distorted with the analytic Jacobian, starting at the
// distorted point and halving steps that would increase the residual. Converges quadratically for real
// lenses (the TUM fr1 model reaches 1e-12 in 3 to 5 steps across the image); `converged` is false when the
// tolerance is not reached in max_iterations or the Jacobian is singular (e.g. beyond
// MonotonicDistortionRadius). options must be valid (programmer error otherwise).
UndistortResult Undistort(const Eigen::Vector2d& distorted, const RadialTangentialDistortion& distortion,
                          const UndistortOptions& options = UndistortOptions());

// Pixel-level convenience: distorted pixel of `calibration` -> pixel of the same intrinsics without
// distortion. Fails (InvalidArgument for a bad calibration, OutOfRange when Undistort does not converge).
absl::StatusOr<Eigen::Vector2d> UndistortPixel(const Eigen::Vector2d& pixel,
                                               const CameraCalibration& calibration,
                                               const UndistortOptions& options = UndistortOptions());

// For every pixel of an undistorted output camera, the position in the distorted source image that sees the
// same ray: source = K_source * Distort(K_output^-1 * output_pixel). No iteration is needed because the table
// is built in the forward direction.
struct UndistortionMap {
  int source_width = 0;  // size of the distorted input images the map applies to
  int source_height = 0;
  CameraCalibration output;  // output camera (zero distortion); its width x height is the table size
  // Row-major over output pixels: source pixel coordinates (pixel centres at integers). NaN where the ray
  // is outside the distortion model's monotonic range.
  std::vector<float> source_x;
  std::vector<float> source_y;
};

// Output camera = `output` (its distortion must be zero). Errors: invalid calibrations, distorted output.
absl::StatusOr<UndistortionMap> BuildUndistortionMap(const CameraCalibration& source,
                                                     const CameraCalibration& output);
// Output camera = source's size and intrinsics without distortion ("remove the distortion in place").
absl::StatusOr<UndistortionMap> BuildUndistortionMap(const CameraCalibration& source);

// Resamples a distorted image into the map's output camera. Colour uses bilinear interpolation, with
// sources within half a pixel of the border clamped to the edge pixels; output pixels whose source lies
// farther outside the image (or is NaN) are black. Errors when the image size differs from the map's source.
absl::StatusOr<RgbImage> RemapRgbBilinear(const RgbImage& image, const UndistortionMap& map);

// Depth uses the nearest source pixel: interpolating across an occlusion edge would invent depths on
// neither surface. Values (z-depth) are copied unchanged, which is exact because undistortion re-maps
// pixels of the same ray and leaves the 3D point, hence its z, unchanged. Pixels without source get 0
// (invalid).
absl::StatusOr<DepthImage> RemapDepthNearest(const DepthImage& image, const UndistortionMap& map);

}  // namespace hislam
