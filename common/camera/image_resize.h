// DROID-SLAM-style input preparation: scale the image to about a target pixel area, crop it to a multiple of
// 8 (the network works at 1/8 resolution), and update the intrinsics exactly.
//
// Pixel centres sit at integer coordinates (see pinhole_camera.h). Scaling by s = new size / old size maps a
// position u to (u + 0.5) * s - 0.5, so the image edges stay fixed; cropping then subtracts the crop offset:
//   fx' = fx * sx,  cx' = (cx + 0.5) * sx - 0.5 - crop_x   (likewise fy', cy' with sy, crop_y).
// The per-axis scales sx = resized_width / width and sy = resized_height / height are the actual ratios after
// rounding to whole pixels, so they can differ slightly from each other and from the nominal scale.
// The image resampling below uses the same geometry, so a 3D point lands on the same image content before
// and after the resize.
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"

namespace hislam {

// Where the crop to a multiple of `multiple` takes its window from the resized image.
enum class CropAnchor {
  kTopLeft,  // keep the top-left corner and drop the right / bottom remainder (what DROID-SLAM's demo does)
  kCenter,   // drop the remainder evenly on both sides (the extra pixel of an odd remainder on the
             // right/bottom)
};

struct ResizeOptions {
  double target_area = 384.0 * 512.0;  // pixels; the resized image (before cropping) has about this area
  int multiple = 8;                    // output width and height are multiples of this (1/8 feature maps)
  CropAnchor crop_anchor = CropAnchor::kTopLeft;  // DROID-SLAM's choice; principal points stay put otherwise

  absl::Status Validate() const;
};

// The resize and crop for one input size; the same for every frame of a sequence.
struct ResizeGeometry {
  int input_width = 0;
  int input_height = 0;
  int resized_width = 0;  // round(input_width * s) with s = sqrt(target_area / (input_width * input_height))
  int resized_height = 0;
  int crop_x = 0;  // top-left of the output window inside the resized image
  int crop_y = 0;
  int output_width = 0;  // resized size rounded down to a multiple of ResizeOptions::multiple
  int output_height = 0;

  double ScaleX() const { return static_cast<double>(resized_width) / input_width; }
  double ScaleY() const { return static_cast<double>(resized_height) / input_height; }
};

// Errors: non-positive input size, invalid options, or a resized size smaller than `multiple`.
// 640x480 -> s = 0.8, resized 512x384, output 512x384 (no crop). Replica's 1200x680 -> resized 589x334,
// output 584x328 (crop (0, 0) top-left, (2, 3) centred).
absl::StatusOr<ResizeGeometry> ComputeResizeGeometry(int width, int height,
                                                     const ResizeOptions& options = ResizeOptions());

// fx * sx, (cx + 0.5) * sx - 0.5 - crop_x, likewise for y.
PinholeIntrinsics ResizeIntrinsics(const PinholeIntrinsics& intrinsics, const ResizeGeometry& geometry);

// Calibration of the output images: resized intrinsics, output size, unchanged distortion coefficients (they
// act on normalised coordinates). Errors when the calibration is invalid or its size is not the geometry's
// input.
absl::StatusOr<CameraCalibration> ResizeCalibration(const CameraCalibration& calibration,
                                                    const ResizeGeometry& geometry);

// Colour resampling, separable per axis: area averaging along an axis that shrinks (each output pixel is the
// mean of the input area it covers, partially covered input pixels weighted by the covered fraction, like
// OpenCV's INTER_AREA) and bilinear interpolation along an axis that grows (edge pixels replicated). Rounds
// to the nearest 8-bit value. Errors for a malformed image or non-positive size.
absl::StatusOr<RgbImage> ResizeRgb(const RgbImage& image, int width, int height);

// Depth resampling by nearest neighbour: each output pixel copies the input pixel containing its centre,
// floor((u + 0.5) / s). Averaging would blend depths across occlusion edges into values on neither surface
// and would mix invalid (0) pixels into valid ones; nearest keeps every value a real measurement.
absl::StatusOr<DepthImage> ResizeDepth(const DepthImage& image, int width, int height);

// Resize to geometry.resized_* then crop to the output window (computed directly, without the full-size
// intermediate). Errors when the image size is not the geometry's input size.
absl::StatusOr<RgbImage> ApplyResize(const RgbImage& image, const ResizeGeometry& geometry);
absl::StatusOr<DepthImage> ApplyResize(const DepthImage& image, const ResizeGeometry& geometry);

struct ResizedFrame {
  ResizeGeometry geometry;
  CameraCalibration calibration;  // of the output images
  RgbImage rgb;
  DepthImage depth;  // empty unless a depth image was given
};

// One-call preparation of a frame: geometry from the calibration's size, resized calibration and images.
// depth may be null. Errors when the calibration is invalid or an image size differs from the calibration's.
absl::StatusOr<ResizedFrame> ResizeFrame(const CameraCalibration& calibration, const RgbImage& rgb,
                                         const DepthImage* depth = nullptr,
                                         const ResizeOptions& options = ResizeOptions());

}  // namespace hislam
