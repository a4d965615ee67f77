// Pinhole intrinsics with optional radial-tangential (Brown-Conrady / OpenCV "plumb bob") distortion.
//
// Pixel convention used throughout the camera layer: pixel (u, v) = (column, row) has its centre at integer
// coordinates, so the image covers [-0.5, width - 0.5) x [-0.5, height - 0.5). Every resize and downsampling
// formula (image_resize.h, ScaleIntrinsics, projection_tensor.h) follows from this convention.
#pragma once

#include <Eigen/Core>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace hislam {

struct PinholeIntrinsics {
  double fx = 0.0;  // focal length in pixels
  double fy = 0.0;
  double cx = 0.0;  // principal point in pixels (pixel centres at integer coordinates)
  double cy = 0.0;

  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
    return k;
  }
};

// x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2), y likewise (OpenCV's order k1 k2 p1
// p2 k3).
struct RadialTangentialDistortion {
  double k1 = 0.0, k2 = 0.0, p1 = 0.0, p2 = 0.0, k3 = 0.0;
  bool IsZero() const { return k1 == 0.0 && k2 == 0.0 && p1 == 0.0 && p2 == 0.0 && k3 == 0.0; }
};

struct CameraCalibration {
  int width = 0;  // image size in pixels
  int height = 0;
  PinholeIntrinsics intrinsics;
  RadialTangentialDistortion distortion;

  // OK when the size is positive and every parameter is finite with positive focal lengths.
  absl::Status Validate() const;
};

// Points with z at or below this (in the points' units) are not projected: they are behind or on the camera
// plane, where the pinhole model has no image.
inline constexpr double kMinProjectionDepth = 1e-9;

// Pixel (u, v) <-> normalised image coordinates (x / z, y / z) of an undistorted pinhole camera.
// Argument order everywhere in the camera layer: the data first, the intrinsics after (as in
// projection_tensor.h).
Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& pixel, const PinholeIntrinsics& intrinsics);
Eigen::Vector2d NormalizedToPixel(const Eigen::Vector2d& normalized, const PinholeIntrinsics& intrinsics);

// Projects a point in camera coordinates (x right, y down, z forward). Returns false, leaving *pixel
// untouched, when point_in_camera.z() <= min_depth.
bool Project(const Eigen::Vector3d& point_in_camera, const PinholeIntrinsics& intrinsics,
             Eigen::Vector2d* pixel, double min_depth = kMinProjectionDepth);

// Back-projection with inverse depth, the parameterisation DROID-SLAM's bundle adjustment optimises:
// X = [(u - cx) / fx, (v - cy) / fy, 1] / inverse_depth. inverse_depth must be non-zero (infinite points
// have no finite coordinates; callers clamp, e.g. to >= 0.001 as DROID does).
Eigen::Vector3d BackProject(const Eigen::Vector2d& pixel, double inverse_depth,
                            const PinholeIntrinsics& intrinsics);

// Intrinsics of the same camera after scaling the image by (scale_x, scale_y) (new size / old size), with
// pixel centres at integer coordinates: a point at pixel u lands at (u + 0.5) * scale_x - 0.5. For example
// the 1/8 resolution of DROID's feature maps is ScaleIntrinsics(k, 1.0 / 8, 1.0 / 8).
PinholeIntrinsics ScaleIntrinsics(const PinholeIntrinsics& intrinsics, double scale_x, double scale_y);

// Intrinsics after cutting the image to the window whose top-left pixel is (crop_x, crop_y).
PinholeIntrinsics CropIntrinsics(const PinholeIntrinsics& intrinsics, double crop_x, double crop_y);

// Contents of a `calib.txt` line: `fx fy cx cy [k1 k2 p1 p2 [k3]]`.
struct CalibrationLine {
  PinholeIntrinsics intrinsics;
  RadialTangentialDistortion distortion;  // zero when the line has 4 numbers; k3 = 0 with 8 numbers

  // Pairs the parsed parameters with an image size (the line does not store one) and validates the result.
  absl::StatusOr<CameraCalibration> WithImageSize(int width, int height) const;
};

// Parses `fx fy cx cy [k1 k2 p1 p2 [k3]]`, numbers separated by spaces, tabs or commas. Exactly 4, 8 or 9
// numbers; anything else, a token that is not a number, or a non-finite value (nan, inf) is an
// InvalidArgument error whose message quotes the offending token. The message does not name a file: the
// caller (e.g. the image-folder reader) prefixes the path and line number.
absl::StatusOr<CalibrationLine> ParseCalibrationLine(absl::string_view line);

}  // namespace hislam
