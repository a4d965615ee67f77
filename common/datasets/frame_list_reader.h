// The reader behind every dataset stored as one image file per frame (TUM, Replica, ScanNet, image folders):
// the format-specific code resolves the file list, timestamps, poses and intrinsics once, and this class
// decodes the images frame by frame.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/datasets/dataset_reader.h"
#include "common/geometry/se3.h"

namespace hislam {

struct FrameListEntry {
  int64_t index = 0;  // position in the whole sequence
  int64_t timestamp_ns = 0;
  std::string rgb_path;
  std::optional<std::string> depth_path;  // a depth PNG, when this frame has one
  std::optional<Se3d> world_from_camera;  // ground truth, when this frame has it
};

struct FrameListDepthFormat {
  double units_per_meter = 1000.0;  // stored PNG value per metre of depth
  // Depth stored at another resolution than colour (ScanNet: 640x480 depth for 1296x968 colour) is resampled
  // to the colour size by nearest neighbour (ResizeDepth in common/camera/image_resize.h: no blending across
  // depth edges); otherwise a size mismatch is an error.
  bool resize_to_rgb = false;
};

class FrameListReader final : public DatasetReader {
 public:
  // `entries` are the frames to yield, already selected by stride / max_frames. The first colour image is
  // decoded here, to give the calibration its size; an empty list is an error naming `path`.
  static absl::StatusOr<std::unique_ptr<FrameListReader>> Create(std::string format_name, std::string path,
                                                                 std::vector<FrameListEntry> entries,
                                                                 const CalibrationLine& intrinsics,
                                                                 const FrameListDepthFormat& depth_format,
                                                                 std::string extra_description = "");

  const CameraCalibration& calibration() const override { return calibration_; }
  std::optional<int64_t> NumFrames() const override { return static_cast<int64_t>(entries_.size()); }
  absl::StatusOr<std::optional<Frame>> Next() override;
  std::string Describe() const override;

 private:
  FrameListReader() = default;
  absl::StatusOr<Frame> Load(const FrameListEntry& entry, RgbImage rgb);

  std::string format_name_;
  std::string path_;
  std::string extra_description_;
  std::vector<FrameListEntry> entries_;
  CameraCalibration calibration_;
  FrameListDepthFormat depth_format_;
  size_t next_ = 0;
  std::optional<RgbImage> first_rgb_;  // decoded by Create, handed out by the first Next()
};

}  // namespace hislam
