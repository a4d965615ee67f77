#include "common/camera/distortion.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/core/check.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// Derivative of the radial map r -> r * (1 + k1 r^2 + k2 r^4 + k3 r^6) with respect to r, written in s = r^2.
double RadialSlope(const RadialTangentialDistortion& d, double s) {
  return 1.0 + s * (3.0 * d.k1 + s * (5.0 * d.k2 + s * 7.0 * d.k3));
}

// Rows of output pixels handled per ParallelFor task: enough work to amortise a thread start.
constexpr int64_t kRowsPerTask = 32;

}  // namespace

Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted, const RadialTangentialDistortion& d,
                        Eigen::Matrix2d* jacobian) {
  const double x = undistorted.x();
  const double y = undistorted.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const Eigen::Vector2d distorted(x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
                                  y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y);
  if (jacobian != nullptr) {
    // d(radial)/dx = 2 x * radial_r2 with radial_r2 = d(radial)/d(r^2).
    const double radial_r2 = d.k1 + r2 * (2.0 * d.k2 + r2 * 3.0 * d.k3);
    const double off_diagonal = 2.0 * x * y * radial_r2 + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    (*jacobian) << radial + 2.0 * x * x * radial_r2 + 2.0 * d.p1 * y + 6.0 * d.p2 * x, off_diagonal,
        off_diagonal, radial + 2.0 * y * y * radial_r2 + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
  }
  return distorted;
}

double MonotonicDistortionRadius(const RadialTangentialDistortion& d) {
  // Scan for the first sign change of the slope, then bisect; the slope is 1 at r = 0.
  constexpr double kStep = 1e-3;
  double previous = 0.0;
  for (double r = kStep; r <= kMaxSearchedDistortionRadius; r += kStep) {
    if (RadialSlope(d, r * r) <= 0.0) {
      double lo = previous;
      double hi = r;
      for (int i = 0; i < 60; ++i) {
        const double mid = 0.5 * (lo + hi);
        (RadialSlope(d, mid * mid) > 0.0 ? lo : hi) = mid;
      }
      return lo;
    }
    previous = r;
  }
  return kMaxSearchedDistortionRadius;
}

absl::Status UndistortOptions::Validate() const {
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("UndistortOptions: max_iterations must be >= 1, got ", max_iterations));
  }
  if (!std::isfinite(tolerance) || tolerance <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("UndistortOptions: tolerance must be finite and > 0, got ", tolerance));
  }
  return absl::OkStatus();
}

UndistortResult Undistort(const Eigen::Vector2d& distorted, const RadialTangentialDistortion& distortion,
                          const UndistortOptions& options) {
  HISLAM_CHECK(options.Validate().ok());
  UndistortResult result;
  Eigen::Vector2d x = distorted;
  Eigen::Matrix2d jacobian;
  Eigen::Vector2d error = Distort(x, distortion, &jacobian) - distorted;
  double residual = error.norm();
  while (true) {
    if (residual <= options.tolerance) {
      result.converged = true;
      break;
    }
    if (result.iterations >= options.max_iterations) break;
    const double det = jacobian.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-12) break;  // singular: at or past a fold of the model
    const Eigen::Vector2d step = jacobian.inverse() * error;
    // Newton's step, halved while it would not reduce the residual (guards against overshooting where the
    // polynomial bends strongly near the image corners).
    Eigen::Vector2d candidate;
    Eigen::Matrix2d candidate_jacobian;
    Eigen::Vector2d candidate_error;
    double candidate_residual = residual;
    double t = 1.0;
    for (int halving = 0; halving < 30; ++halving, t *= 0.5) {
      candidate = x - t * step;
      candidate_error = Distort(candidate, distortion, &candidate_jacobian) - distorted;
      candidate_residual = candidate_error.norm();
      if (candidate_residual < residual) break;
    }
    ++result.iterations;
    if (!(candidate_residual < residual)) break;  // no descent left: numerical floor or a bad region
    x = candidate;
    jacobian = candidate_jacobian;
    error = candidate_error;
    residual = candidate_residual;
  }
  result.undistorted = x;
  result.residual = residual;
  return result;
}

absl::StatusOr<Eigen::Vector2d> UndistortPixel(const Eigen::Vector2d& pixel,
                                               const CameraCalibration& calibration,
                                               const UndistortOptions& options) {
  RETURN_IF_ERROR(calibration.Validate());
  RETURN_IF_ERROR(options.Validate());
  const UndistortResult result =
      Undistort(PixelToNormalized(pixel, calibration.intrinsics), calibration.distortion, options);
  if (!result.converged) {
    return absl::OutOfRangeError(absl::StrCat("UndistortPixel: no convergence for pixel (", pixel.x(), ", ",
                                              pixel.y(), ") after ", result.iterations,
                                              " iterations, residual ", result.residual));
  }
  return NormalizedToPixel(result.undistorted, calibration.intrinsics);
}

absl::StatusOr<UndistortionMap> BuildUndistortionMap(const CameraCalibration& source,
                                                     const CameraCalibration& output) {
  if (absl::Status status = source.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("BuildUndistortionMap: source ", status.message()));
  }
  if (absl::Status status = output.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("BuildUndistortionMap: output ", status.message()));
  }
  if (!output.distortion.IsZero()) {
    return absl::InvalidArgumentError("BuildUndistortionMap: the output camera must have zero distortion");
  }
  UndistortionMap map;
  map.source_width = source.width;
  map.source_height = source.height;
  map.output = output;
  const size_t count = static_cast<size_t>(output.width) * output.height;
  map.source_x.resize(count);
  map.source_y.resize(count);
  const double max_radius = MonotonicDistortionRadius(source.distortion);
  ParallelFor(
      output.height,
      [&](int64_t row_begin, int64_t row_end) {
        for (int64_t v = row_begin; v < row_end; ++v) {
          for (int u = 0; u < output.width; ++u) {
            const size_t index = static_cast<size_t>(v) * output.width + u;
            const Eigen::Vector2d normalized =
                PixelToNormalized(Eigen::Vector2d(u, static_cast<double>(v)), output.intrinsics);
            if (!(normalized.norm() < max_radius)) {
              map.source_x[index] = map.source_y[index] = std::numeric_limits<float>::quiet_NaN();
              continue;
            }
            const Eigen::Vector2d pixel =
                NormalizedToPixel(Distort(normalized, source.distortion), source.intrinsics);
            map.source_x[index] = static_cast<float>(pixel.x());
            map.source_y[index] = static_cast<float>(pixel.y());
          }
        }
      },
      kRowsPerTask);
  return map;
}

absl::StatusOr<UndistortionMap> BuildUndistortionMap(const CameraCalibration& source) {
  CameraCalibration output = source;
  output.distortion = RadialTangentialDistortion();
  return BuildUndistortionMap(source, output);
}

namespace {

absl::Status CheckMapApplies(int width, int height, const UndistortionMap& map, const char* function) {
  if (width != map.source_width || height != map.source_height) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": image is ", width, "x", height,
                                                   " but the undistortion map expects ", map.source_width,
                                                   "x", map.source_height));
  }
  const size_t count = static_cast<size_t>(map.output.width) * map.output.height;
  if (map.output.width <= 0 || map.output.height <= 0 || map.source_x.size() != count ||
      map.source_y.size() != count) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": malformed undistortion map"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RgbImage> RemapRgbBilinear(const RgbImage& image, const UndistortionMap& map) {
  RETURN_IF_ERROR(CheckMapApplies(image.width, image.height, map, "RemapRgbBilinear"));
  if (image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3) {
    return absl::InvalidArgumentError(
        "RemapRgbBilinear: pixel buffer size does not match width x height x 3");
  }
  RgbImage out(map.output.width, map.output.height);
  const float max_x = static_cast<float>(image.width) - 0.5f;
  const float max_y = static_cast<float>(image.height) - 0.5f;
  ParallelFor(
      out.height,
      [&](int64_t row_begin, int64_t row_end) {
        for (int64_t v = row_begin; v < row_end; ++v) {
          for (int u = 0; u < out.width; ++u) {
            const size_t index = static_cast<size_t>(v) * out.width + u;
            const float sx = map.source_x[index];
            const float sy = map.source_y[index];
            // Negated test so that NaN sources fall through to black.
            if (!(sx >= -0.5f && sx <= max_x && sy >= -0.5f && sy <= max_y)) continue;
            const float x = std::clamp(sx, 0.0f, static_cast<float>(image.width - 1));
            const float y = std::clamp(sy, 0.0f, static_cast<float>(image.height - 1));
            const int x0 = static_cast<int>(x);
            const int y0 = static_cast<int>(y);
            const int x1 = std::min(x0 + 1, image.width - 1);
            const int y1 = std::min(y0 + 1, image.height - 1);
            const float ax = x - x0;
            const float ay = y - y0;
            const uint8_t* p00 = image.at(x0, y0);
            const uint8_t* p10 = image.at(x1, y0);
            const uint8_t* p01 = image.at(x0, y1);
            const uint8_t* p11 = image.at(x1, y1);
            uint8_t* dst = out.at(u, static_cast<int>(v));
            for (int c = 0; c < 3; ++c) {
              const float top = p00[c] + ax * (p10[c] - p00[c]);
              const float bottom = p01[c] + ax * (p11[c] - p01[c]);
              const float value = top + ay * (bottom - top);
              dst[c] = static_cast<uint8_t>(std::clamp(value + 0.5f, 0.0f, 255.0f));
            }
          }
        }
      },
      kRowsPerTask);
  return out;
}

absl::StatusOr<DepthImage> RemapDepthNearest(const DepthImage& image, const UndistortionMap& map) {
  RETURN_IF_ERROR(CheckMapApplies(image.width, image.height, map, "RemapDepthNearest"));
  if (image.meters.size() != static_cast<size_t>(image.width) * image.height) {
    return absl::InvalidArgumentError("RemapDepthNearest: depth buffer size does not match width x height");
  }
  DepthImage out(map.output.width, map.output.height);
  ParallelFor(
      out.height,
      [&](int64_t row_begin, int64_t row_end) {
        for (int64_t v = row_begin; v < row_end; ++v) {
          for (int u = 0; u < out.width; ++u) {
            const size_t index = static_cast<size_t>(v) * out.width + u;
            const float sx = std::floor(map.source_x[index] + 0.5f);
            const float sy = std::floor(map.source_y[index] + 0.5f);
            if (!(sx >= 0.0f && sx < image.width && sy >= 0.0f && sy < image.height)) continue;
            out.at(u, static_cast<int>(v)) = image.at(static_cast<int>(sx), static_cast<int>(sy));
          }
        }
      },
      kRowsPerTask);
  return out;
}

}  // namespace hislam
