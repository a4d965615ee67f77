#include "common/camera/image_resize.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// Largest resized side accepted: keeps every index and buffer size far inside int / size_t limits.
constexpr double kMaxResizedSide = 65536.0;
constexpr int64_t kRowsPerTask = 32;

// Input taps of one output index along one axis: output[o] = sum_k weights[k] * input[indices[k]] for
// k in [offsets[o], offsets[o + 1]).
struct AxisTaps {
  std::vector<int> offsets;
  std::vector<int> indices;
  std::vector<float> weights;
};

// Taps mapping output indices [crop, crop + out_size) of an in_size -> resized_size resampling back to the
// input. Shrinking: box filter over the output pixel's footprint [o, o + 1) / s in input edge coordinates
// (pixel j covers [j, j + 1)), weights = covered length / footprint length. Growing: linear interpolation at
// the centre (o + 0.5) / s - 0.5, clamped to the edge pixels.
AxisTaps BuildAxisTaps(int in_size, int resized_size, int crop, int out_size) {
  AxisTaps taps;
  taps.offsets.reserve(out_size + 1);
  taps.offsets.push_back(0);
  const double inverse_scale = static_cast<double>(in_size) / resized_size;
  for (int o = 0; o < out_size; ++o) {
    const int i = o + crop;
    if (resized_size == in_size) {
      taps.indices.push_back(i);
      taps.weights.push_back(1.0f);
    } else if (resized_size < in_size) {
      const double lo = i * inverse_scale;
      const double hi = std::min<double>((i + 1) * inverse_scale, in_size);
      const int first = static_cast<int>(std::floor(lo));
      const int last = std::min(in_size - 1, static_cast<int>(std::ceil(hi)) - 1);
      for (int j = first; j <= last; ++j) {
        const double covered = std::min<double>(hi, j + 1) - std::max<double>(lo, j);
        if (covered <= 1e-12) continue;  // rounding at exact pixel boundaries
        taps.indices.push_back(j);
        taps.weights.push_back(static_cast<float>(covered / (hi - lo)));
      }
    } else {
      const double position = std::clamp((i + 0.5) * inverse_scale - 0.5, 0.0, in_size - 1.0);
      const int j0 = static_cast<int>(position);
      const int j1 = std::min(j0 + 1, in_size - 1);
      const double fraction = position - j0;
      taps.indices.push_back(j0);
      taps.weights.push_back(static_cast<float>(1.0 - fraction));
      if (j1 != j0 && fraction > 0.0) {
        taps.indices.push_back(j1);
        taps.weights.push_back(static_cast<float>(fraction));
      }
    }
    taps.offsets.push_back(static_cast<int>(taps.indices.size()));
  }
  return taps;
}

// Separable resampling of an interleaved 8-bit RGB image into the window [crop, crop + out) of a resized
// image.
RgbImage ResampleRgb(const RgbImage& image, int resized_width, int resized_height, int crop_x, int crop_y,
                     int out_width, int out_height) {
  const AxisTaps x_taps = BuildAxisTaps(image.width, resized_width, crop_x, out_width);
  const AxisTaps y_taps = BuildAxisTaps(image.height, resized_height, crop_y, out_height);
  // Horizontal pass over every input row, kept in float so the vertical pass adds no extra rounding.
  std::vector<float> rows(static_cast<size_t>(image.height) * out_width * 3);
  ParallelFor(
      image.height,
      [&](int64_t begin, int64_t end) {
        for (int64_t y = begin; y < end; ++y) {
          const uint8_t* src = image.pixels.data() + static_cast<size_t>(y) * image.width * 3;
          float* dst = rows.data() + static_cast<size_t>(y) * out_width * 3;
          for (int o = 0; o < out_width; ++o) {
            float sum[3] = {0.0f, 0.0f, 0.0f};
            for (int k = x_taps.offsets[o]; k < x_taps.offsets[o + 1]; ++k) {
              const uint8_t* p = src + static_cast<size_t>(x_taps.indices[k]) * 3;
              const float w = x_taps.weights[k];
              sum[0] += w * p[0];
              sum[1] += w * p[1];
              sum[2] += w * p[2];
            }
            dst[3 * o] = sum[0];
            dst[3 * o + 1] = sum[1];
            dst[3 * o + 2] = sum[2];
          }
        }
      },
      kRowsPerTask);
  RgbImage out(out_width, out_height);
  ParallelFor(
      out_height,
      [&](int64_t begin, int64_t end) {
        std::vector<float> sum(static_cast<size_t>(out_width) * 3);
        for (int64_t o = begin; o < end; ++o) {
          std::fill(sum.begin(), sum.end(), 0.0f);
          for (int k = y_taps.offsets[o]; k < y_taps.offsets[o + 1]; ++k) {
            const float* src = rows.data() + static_cast<size_t>(y_taps.indices[k]) * out_width * 3;
            const float w = y_taps.weights[k];
            for (size_t n = 0; n < sum.size(); ++n) sum[n] += w * src[n];
          }
          uint8_t* dst = out.pixels.data() + static_cast<size_t>(o) * out_width * 3;
          for (size_t n = 0; n < sum.size(); ++n) {
            dst[n] = static_cast<uint8_t>(std::clamp(sum[n] + 0.5f, 0.0f, 255.0f));
          }
        }
      },
      kRowsPerTask);
  return out;
}

// Input index holding the centre of output index o + crop: floor((i + 0.5) / s), clamped.
std::vector<int> NearestIndices(int in_size, int resized_size, int crop, int out_size) {
  std::vector<int> indices(out_size);
  const double inverse_scale = static_cast<double>(in_size) / resized_size;
  for (int o = 0; o < out_size; ++o) {
    const int j = static_cast<int>(std::floor((o + crop + 0.5) * inverse_scale));
    indices[o] = std::clamp(j, 0, in_size - 1);
  }
  return indices;
}

DepthImage ResampleDepth(const DepthImage& image, int resized_width, int resized_height, int crop_x,
                         int crop_y, int out_width, int out_height) {
  const std::vector<int> xs = NearestIndices(image.width, resized_width, crop_x, out_width);
  const std::vector<int> ys = NearestIndices(image.height, resized_height, crop_y, out_height);
  DepthImage out(out_width, out_height);
  for (int v = 0; v < out_height; ++v) {
    for (int u = 0; u < out_width; ++u) out.at(u, v) = image.at(xs[u], ys[v]);
  }
  return out;
}

absl::Status CheckRgb(const RgbImage& image, const char* function) {
  if (image.width <= 0 || image.height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(function, ": empty image (", image.width, "x", image.height, ")"));
  }
  if (image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": pixel buffer holds ", image.pixels.size(),
                                                   " bytes, expected ", image.width, "x", image.height,
                                                   "x3"));
  }
  return absl::OkStatus();
}

absl::Status CheckDepth(const DepthImage& image, const char* function) {
  if (image.width <= 0 || image.height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(function, ": empty depth image (", image.width, "x", image.height, ")"));
  }
  if (image.meters.size() != static_cast<size_t>(image.width) * image.height) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": depth buffer holds ", image.meters.size(),
                                                   " values, expected ", image.width, "x", image.height));
  }
  return absl::OkStatus();
}

absl::Status CheckTargetSize(int width, int height, const char* function) {
  if (width <= 0 || height <= 0 || width > kMaxResizedSide || height > kMaxResizedSide) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": output size must be in [1, ", kMaxResizedSide,
                                                   "], got ", width, "x", height));
  }
  return absl::OkStatus();
}

absl::Status CheckGeometryInput(int width, int height, const ResizeGeometry& geometry, const char* function) {
  if (width != geometry.input_width || height != geometry.input_height) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": image is ", width, "x", height,
                                                   " but the resize geometry is for ", geometry.input_width,
                                                   "x", geometry.input_height));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ResizeOptions::Validate() const {
  if (!std::isfinite(target_area) || target_area < 1.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("ResizeOptions: target_area must be finite and >= 1 pixel, got ", target_area));
  }
  if (multiple < 1) {
    return absl::InvalidArgumentError(absl::StrCat("ResizeOptions: multiple must be >= 1, got ", multiple));
  }
  if (crop_anchor != CropAnchor::kTopLeft && crop_anchor != CropAnchor::kCenter) {
    return absl::InvalidArgumentError("ResizeOptions: crop_anchor is not a CropAnchor value");
  }
  return absl::OkStatus();
}

absl::StatusOr<ResizeGeometry> ComputeResizeGeometry(int width, int height, const ResizeOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("ComputeResizeGeometry: input size must be positive, got ", width, "x", height));
  }
  const double scale = std::sqrt(options.target_area / (static_cast<double>(width) * height));
  const double scaled_width = std::round(width * scale);
  const double scaled_height = std::round(height * scale);
  if (scaled_width > kMaxResizedSide || scaled_height > kMaxResizedSide) {
    return absl::InvalidArgumentError(absl::StrCat("ComputeResizeGeometry: resized size ", scaled_width, "x",
                                                   scaled_height, " exceeds ", kMaxResizedSide,
                                                   " pixels a side"));
  }
  ResizeGeometry geometry;
  geometry.input_width = width;
  geometry.input_height = height;
  geometry.resized_width = static_cast<int>(scaled_width);
  geometry.resized_height = static_cast<int>(scaled_height);
  if (geometry.resized_width < options.multiple || geometry.resized_height < options.multiple) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ComputeResizeGeometry: resized size ", geometry.resized_width, "x", geometry.resized_height,
        " of a ", width, "x", height, " image is smaller than the multiple ", options.multiple));
  }
  geometry.output_width = geometry.resized_width - geometry.resized_width % options.multiple;
  geometry.output_height = geometry.resized_height - geometry.resized_height % options.multiple;
  if (options.crop_anchor == CropAnchor::kCenter) {
    geometry.crop_x = (geometry.resized_width - geometry.output_width) / 2;
    geometry.crop_y = (geometry.resized_height - geometry.output_height) / 2;
  }
  return geometry;
}

PinholeIntrinsics ResizeIntrinsics(const PinholeIntrinsics& intrinsics, const ResizeGeometry& geometry) {
  return CropIntrinsics(ScaleIntrinsics(intrinsics, geometry.ScaleX(), geometry.ScaleY()), geometry.crop_x,
                        geometry.crop_y);
}

absl::StatusOr<CameraCalibration> ResizeCalibration(const CameraCalibration& calibration,
                                                    const ResizeGeometry& geometry) {
  RETURN_IF_ERROR(calibration.Validate());
  RETURN_IF_ERROR(CheckGeometryInput(calibration.width, calibration.height, geometry, "ResizeCalibration"));
  CameraCalibration resized = calibration;
  resized.width = geometry.output_width;
  resized.height = geometry.output_height;
  resized.intrinsics = ResizeIntrinsics(calibration.intrinsics, geometry);
  return resized;
}

absl::StatusOr<RgbImage> ResizeRgb(const RgbImage& image, int width, int height) {
  RETURN_IF_ERROR(CheckRgb(image, "ResizeRgb"));
  RETURN_IF_ERROR(CheckTargetSize(width, height, "ResizeRgb"));
  return ResampleRgb(image, width, height, 0, 0, width, height);
}

absl::StatusOr<DepthImage> ResizeDepth(const DepthImage& image, int width, int height) {
  RETURN_IF_ERROR(CheckDepth(image, "ResizeDepth"));
  RETURN_IF_ERROR(CheckTargetSize(width, height, "ResizeDepth"));
  return ResampleDepth(image, width, height, 0, 0, width, height);
}

absl::StatusOr<RgbImage> ApplyResize(const RgbImage& image, const ResizeGeometry& geometry) {
  RETURN_IF_ERROR(CheckRgb(image, "ApplyResize"));
  RETURN_IF_ERROR(CheckGeometryInput(image.width, image.height, geometry, "ApplyResize"));
  return ResampleRgb(image, geometry.resized_width, geometry.resized_height, geometry.crop_x, geometry.crop_y,
                     geometry.output_width, geometry.output_height);
}

absl::StatusOr<DepthImage> ApplyResize(const DepthImage& image, const ResizeGeometry& geometry) {
  RETURN_IF_ERROR(CheckDepth(image, "ApplyResize"));
  RETURN_IF_ERROR(CheckGeometryInput(image.width, image.height, geometry, "ApplyResize"));
  return ResampleDepth(image, geometry.resized_width, geometry.resized_height, geometry.crop_x,
                       geometry.crop_y, geometry.output_width, geometry.output_height);
}

absl::StatusOr<ResizedFrame> ResizeFrame(const CameraCalibration& calibration, const RgbImage& rgb,
                                         const DepthImage* depth, const ResizeOptions& options) {
  RETURN_IF_ERROR(calibration.Validate());
  ResizedFrame frame;
  ASSIGN_OR_RETURN(frame.geometry, ComputeResizeGeometry(calibration.width, calibration.height, options));
  ASSIGN_OR_RETURN(frame.calibration, ResizeCalibration(calibration, frame.geometry));
  ASSIGN_OR_RETURN(frame.rgb, ApplyResize(rgb, frame.geometry));
  if (depth != nullptr) {
    ASSIGN_OR_RETURN(frame.depth, ApplyResize(*depth, frame.geometry));
  }
  return frame;
}

}  // namespace hislam
