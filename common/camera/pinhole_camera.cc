#include "common/camera/pinhole_camera.h"

#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

absl::Status RequireFinite(double value, absl::string_view name) {
  if (!std::isfinite(value)) {
    return absl::InvalidArgumentError(
        absl::StrCat("camera calibration: ", name, " must be finite, got ", value));
  }
  return absl::OkStatus();
}

absl::Status RequirePositive(double value, absl::string_view name) {
  if (!std::isfinite(value) || value <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("camera calibration: ", name, " must be finite and > 0, got ", value));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CameraCalibration::Validate() const {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("camera calibration: width and height must be > 0, got ", width, "x", height));
  }
  for (const auto& [value, name] :
       {std::pair<double, const char*>{intrinsics.fx, "fx"}, {intrinsics.fy, "fy"}}) {
    RETURN_IF_ERROR(RequirePositive(value, name));
  }
  for (const auto& [value, name] : {std::pair<double, const char*>{intrinsics.cx, "cx"},
                                    {intrinsics.cy, "cy"},
                                    {distortion.k1, "k1"},
                                    {distortion.k2, "k2"},
                                    {distortion.p1, "p1"},
                                    {distortion.p2, "p2"},
                                    {distortion.k3, "k3"}}) {
    RETURN_IF_ERROR(RequireFinite(value, name));
  }
  return absl::OkStatus();
}

Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& pixel, const PinholeIntrinsics& intrinsics) {
  return Eigen::Vector2d((pixel.x() - intrinsics.cx) / intrinsics.fx,
                         (pixel.y() - intrinsics.cy) / intrinsics.fy);
}

Eigen::Vector2d NormalizedToPixel(const Eigen::Vector2d& normalized, const PinholeIntrinsics& intrinsics) {
  return Eigen::Vector2d(intrinsics.fx * normalized.x() + intrinsics.cx,
                         intrinsics.fy * normalized.y() + intrinsics.cy);
}

bool Project(const Eigen::Vector3d& point_in_camera, const PinholeIntrinsics& intrinsics,
             Eigen::Vector2d* pixel, double min_depth) {
  // Written as a negated comparison so that a NaN depth also counts as not projectable.
  if (!(point_in_camera.z() > min_depth)) return false;
  *pixel = NormalizedToPixel(point_in_camera.head<2>() / point_in_camera.z(), intrinsics);
  return true;
}

Eigen::Vector3d BackProject(const Eigen::Vector2d& pixel, double inverse_depth,
                            const PinholeIntrinsics& intrinsics) {
  const Eigen::Vector2d normalized = PixelToNormalized(pixel, intrinsics);
  return Eigen::Vector3d(normalized.x(), normalized.y(), 1.0) / inverse_depth;
}

PinholeIntrinsics ScaleIntrinsics(const PinholeIntrinsics& intrinsics, double scale_x, double scale_y) {
  // A continuous image position u (pixel centres at integers) sits at u + 0.5 from the left image edge; the
  // edge stays fixed under scaling, so u' + 0.5 = (u + 0.5) * scale.
  PinholeIntrinsics scaled;
  scaled.fx = intrinsics.fx * scale_x;
  scaled.fy = intrinsics.fy * scale_y;
  scaled.cx = (intrinsics.cx + 0.5) * scale_x - 0.5;
  scaled.cy = (intrinsics.cy + 0.5) * scale_y - 0.5;
  return scaled;
}

PinholeIntrinsics CropIntrinsics(const PinholeIntrinsics& intrinsics, double crop_x, double crop_y) {
  PinholeIntrinsics cropped = intrinsics;
  cropped.cx -= crop_x;
  cropped.cy -= crop_y;
  return cropped;
}

absl::StatusOr<CameraCalibration> CalibrationLine::WithImageSize(int width, int height) const {
  CameraCalibration calibration;
  calibration.width = width;
  calibration.height = height;
  calibration.intrinsics = intrinsics;
  calibration.distortion = distortion;
  RETURN_IF_ERROR(calibration.Validate());
  return calibration;
}

absl::StatusOr<CalibrationLine> ParseCalibrationLine(absl::string_view line) {
  const std::vector<absl::string_view> tokens =
      absl::StrSplit(line, absl::ByAnyChar(" \t,\r\n"), absl::SkipEmpty());
  if (tokens.size() != 4 && tokens.size() != 8 && tokens.size() != 9) {
    return absl::InvalidArgumentError(
        absl::StrCat("calibration line '", line,
                     "': expected 4, 8 or 9 numbers (fx fy cx cy [k1 k2 p1 p2 [k3]]), "
                     "got ",
                     tokens.size()));
  }
  static constexpr const char* kNames[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  double values[9] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  for (size_t i = 0; i < tokens.size(); ++i) {
    // SimpleAtod accepts "nan" and "inf", so finiteness is checked separately.
    if (!absl::SimpleAtod(tokens[i], &values[i]) || !std::isfinite(values[i])) {
      return absl::InvalidArgumentError(absl::StrCat("calibration line '", line, "': ", kNames[i], " ('",
                                                     tokens[i], "') is not a finite number"));
    }
  }
  if (values[0] <= 0.0 || values[1] <= 0.0) {
    return absl::InvalidArgumentError(absl::StrCat("calibration line '", line,
                                                   "': focal lengths fx and fy must be > 0, got ", values[0],
                                                   " and ", values[1]));
  }
  CalibrationLine parsed;
  parsed.intrinsics = {values[0], values[1], values[2], values[3]};
  parsed.distortion = {values[4], values[5], values[6], values[7], values[8]};
  return parsed;
}

}  // namespace hislam
