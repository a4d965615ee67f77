// Monocular geometric priors of one frame (HI-SLAM Sec. III-A "Incorporate monocular depth prior", Eq. (2)
// and the normal loss, Eq. (13)) and the prior folder format that users fill from any monocular network.
//
// A prior is relative: its depth has an unknown scale and offset per frame (the JDSA estimates them), so
// the folder's depth values need no particular unit. Normals are unit vectors in the camera frame (x right,
// y down, z forward, the convention of pinhole_camera.h); the mapper rotates them into the world with the
// keyframe's current pose.
//
// Prior folder layout (one file per frame and kind, named by the frame's image file stem, e.g. frame000012
// for results/frame000012.jpg, or by the six-digit frame index, 000012, when no file of that stem exists):
//   DIR/depth/<stem>.png   16-bit PNG, value / depth_units = depth (0 = no prior at the pixel), or
//   DIR/depth/<stem>.npy   2-D float32/float64 NumPy array [H, W] of depth (<= 0 or NaN = no prior);
//                          with PriorFolderOptions::inverse_depth, the values are inverse depths instead.
//   DIR/normal/<stem>.png  8-bit RGB, n = value / 127.5 - 1 per channel (Omnidata's (n + 1) / 2 * 255), or
//   DIR/normal/<stem>.npy  float32/float64 [H, W, 3] unit normals (a zero vector = no prior at the pixel).
// Either kind may be missing for a frame (then that frame has no such prior); the size may differ from the
// image (priors are resized to the tracking resolution with the same geometry as the image).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/image_resize.h"

namespace hislam {

struct MonocularPriors {
  int width = 0;
  int height = 0;
  // Inverse depth (relative scale), width * height values, row-major; 0 = no prior at the pixel. Empty when
  // the frame has no depth prior.
  std::vector<float> inverse_depth;
  // Camera-frame unit normals, width * height * 3 (x, y, z per pixel); a zero vector = no prior. Empty when
  // the frame has no normal prior.
  std::vector<float> normals;

  bool has_depth() const { return !inverse_depth.empty(); }
  bool has_normals() const { return !normals.empty(); }
  size_t PixelCount() const { return static_cast<size_t>(width) * static_cast<size_t>(height); }
  // InvalidArgument for a size that does not match the vectors, negative or non-finite values (invalid
  // pixels must be 0), or normals that are neither unit length (within 1 %) nor zero.
  absl::Status Validate() const;
};

struct PriorFolderOptions {
  // The depth files hold inverse depth (disparity-like network outputs, e.g. MiDaS) instead of depth.
  bool inverse_depth = false;
  // 16-bit PNG depth: stored value per unit of depth (any unit: the prior's scale is estimated). Default
  // 1000, the common millimetre convention.
  double depth_units = 1000.0;

  absl::Status Validate() const;
};

// The priors of one frame from a prior folder (see the file comment): `stem` is the frame's image file
// stem, `index` its frame index (the fallback name). A frame with neither file gives empty priors (OK);
// NotFound when `dir` is not a folder; InvalidArgument / DataLoss for unreadable or malformed files, naming
// the file.
absl::StatusOr<MonocularPriors> ReadPriorFolderFrame(const std::string& dir, const std::string& stem,
                                                     int64_t index, const PriorFolderOptions& options);

// Writes the priors of one frame as DIR/depth/<stem>.png (16-bit depth, depth_units) and
// DIR/normal/<stem>.png, creating the subfolders. Depths beyond the 16-bit range are an error.
absl::Status WritePriorFolderFrame(const std::string& dir, const std::string& stem,
                                   const MonocularPriors& priors, const PriorFolderOptions& options);

// Resampled to width x height by nearest neighbour (like ResizeDepth: no blending across occlusion edges or
// with invalid pixels). Normals keep their direction (resizing the image non-uniformly would tilt them
// slightly; the aspect ratios here change by under 1 %).
absl::StatusOr<MonocularPriors> ResizePriors(const MonocularPriors& priors, int width, int height);
// The image's resize and crop (ApplyResize) applied to priors: resampled to the geometry's resized size
// (from whatever size they have, e.g. a network's output size), then cropped to its output window.
absl::StatusOr<MonocularPriors> ApplyResize(const MonocularPriors& priors, const ResizeGeometry& geometry);

// NumPy .npy float arrays (little-endian float32 or float64, C order), for prior files written from Python.
struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> values;
};
absl::StatusOr<NpyArray> ReadNpy(const std::string& path);
absl::Status WriteNpy(const std::string& path, const NpyArray& array);  // float32

}  // namespace hislam
