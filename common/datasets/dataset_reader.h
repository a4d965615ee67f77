// The interface every dataset reader implements, and the options they share.
//
// A reader yields frames one at a time, in sequence order, at the dataset's own resolution: resizing and
// cropping to the network resolution are a separate step (common/camera), so a reader never changes the
// image size or the intrinsics. Readers fill, per frame:
//   - Frame::index: the frame's position in the whole sequence (before `stride` is applied), from 0;
//   - Frame::timestamp_ns: the dataset's timestamp in integer nanoseconds (index / fps where it has none);
//   - Frame::rgb: 8-bit RGB;
//   - Frame::depth: metric depth in metres (0 = invalid), at the colour image's size, when the dataset has it
//     and DatasetOptions::load_depth is set;
//   - Frame::world_from_camera: ground truth, when the dataset has it for this frame and load_ground_truth;
//   - Frame::source: the colour image's path (or "video.avi#12").
//
// Errors are absl::Status values that name the file and, for text files, the line ("rgb.txt:12: ...").
// Problems found while opening (missing folder, truncated list, bad pose, a corrupt first image, which is
// decoded then for the image size) fail the factory; problems found per frame (corrupt image, size change
// mid-sequence) fail that Next() call. After a failed Next() the reader has moved past the failing frame,
// so a caller may log the error and carry on.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/io/frame.h"

namespace hislam {

struct DatasetOptions {
  // Decode depth images when the dataset has them; off saves the decode time for monocular runs.
  bool load_depth = true;
  // Attach ground-truth poses when the dataset has them.
  bool load_ground_truth = true;
  // TUM RGB-D: an rgb frame takes the nearest depth image / ground-truth pose whose timestamp is at most this
  // far away (seconds, inclusive); frames with none that close get no depth / no pose. TUM's associate.py
  // uses the same 0.02 s default.
  double max_association_dt_s = 0.02;
  // Yield every stride-th frame of the sequence (1 = all), starting with the first.
  int stride = 1;
  // Stop after this many yielded frames (after stride); -1 = no limit.
  int64_t max_frames = -1;
  // A calib.txt (`fx fy cx cy [k1 k2 p1 p2 [k3]]`) that overrides the dataset's own intrinsics. Required for
  // video files and image folders without calib.txt, and for TUM folders whose name does not say
  // freiburg1/2/3 (fr1/2/3).
  std::string calibration_path;
  // Frame rate (Hz) used for timestamps where the dataset has none: timestamp = index / fps (Replica without
  // groundtruth.txt, ScanNet, image folders with non-numeric names, videos whose container reports none).
  double fps = 30.0;
  // Depth PNG scale override (stored units per metre); 0 = the format's own scale: TUM 5000, Replica 6553.5,
  // ScanNet 1000, image folder (depth/ subfolder) 1000 as in ICL-NUIM.
  double depth_units_per_meter = 0.0;

  absl::Status Validate() const;
};

class DatasetReader {
 public:
  virtual ~DatasetReader() = default;

  // Intrinsics and distortion at the dataset's image size (width and height set from the first image).
  virtual const CameraCalibration& calibration() const = 0;

  // Number of frames Next() yields in total (after stride and max_frames); nullopt when unknown in advance
  // (video containers that report no frame count).
  virtual std::optional<int64_t> NumFrames() const = 0;

  // The next frame; nullopt after the last one.
  virtual absl::StatusOr<std::optional<Frame>> Next() = 0;

  // One line for logs: format, path, frame count, size, intrinsics, what depth / ground truth is present.
  virtual std::string Describe() const = 0;
};

}  // namespace hislam
