#include "common/datasets/frame_list_reader.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/camera/image_resize.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/io/image_codec.h"

namespace hislam {

absl::StatusOr<std::unique_ptr<FrameListReader>> FrameListReader::Create(
    std::string format_name, std::string path, std::vector<FrameListEntry> entries,
    const CalibrationLine& intrinsics, const FrameListDepthFormat& depth_format,
    std::string extra_description) {
  if (entries.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", format_name, " dataset has no frames to read"));
  }
  if (!(depth_format.units_per_meter > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": depth scale must be > 0 units per metre, got ", depth_format.units_per_meter));
  }
  std::unique_ptr<FrameListReader> reader(new FrameListReader());
  ASSIGN_OR_RETURN(RgbImage first, ReadRgb(entries.front().rgb_path));
  ASSIGN_OR_RETURN(reader->calibration_, intrinsics.WithImageSize(first.width, first.height));
  reader->format_name_ = std::move(format_name);
  reader->path_ = std::move(path);
  reader->extra_description_ = std::move(extra_description);
  reader->entries_ = std::move(entries);
  reader->depth_format_ = depth_format;
  reader->first_rgb_ = std::move(first);
  return reader;
}

absl::StatusOr<std::optional<Frame>> FrameListReader::Next() {
  if (next_ >= entries_.size()) return std::optional<Frame>();
  const FrameListEntry& entry = entries_[next_++];
  RgbImage rgb;
  if (first_rgb_.has_value()) {
    rgb = std::move(*first_rgb_);
    first_rgb_.reset();
  } else {
    ASSIGN_OR_RETURN(rgb, ReadRgb(entry.rgb_path));
  }
  ASSIGN_OR_RETURN(Frame frame, Load(entry, std::move(rgb)));
  return std::optional<Frame>(std::move(frame));
}

absl::StatusOr<Frame> FrameListReader::Load(const FrameListEntry& entry, RgbImage rgb) {
  if (rgb.width != calibration_.width || rgb.height != calibration_.height) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: image is %dx%d but the sequence started at %dx%d",
                                                      entry.rgb_path, rgb.width, rgb.height,
                                                      calibration_.width, calibration_.height));
  }
  Frame frame;
  frame.index = entry.index;
  frame.timestamp_ns = entry.timestamp_ns;
  frame.rgb = std::move(rgb);
  frame.world_from_camera = entry.world_from_camera;
  frame.source = entry.rgb_path;
  if (entry.depth_path.has_value()) {
    ASSIGN_OR_RETURN(DepthImage depth, ReadDepthPng(*entry.depth_path, depth_format_.units_per_meter));
    if (depth.width != frame.rgb.width || depth.height != frame.rgb.height) {
      if (!depth_format_.resize_to_rgb) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: depth is %dx%d but the colour image %s is %dx%d", *entry.depth_path,
                            depth.width, depth.height, entry.rgb_path, frame.rgb.width, frame.rgb.height));
      }
      ASSIGN_OR_RETURN(depth, ResizeDepth(depth, frame.rgb.width, frame.rgb.height));
    }
    frame.depth = std::move(depth);
  }
  return frame;
}

std::string FrameListReader::Describe() const {
  const int64_t with_depth = std::count_if(entries_.begin(), entries_.end(),
                                           [](const FrameListEntry& e) { return e.depth_path.has_value(); });
  const int64_t with_pose = std::count_if(entries_.begin(), entries_.end(), [](const FrameListEntry& e) {
    return e.world_from_camera.has_value();
  });
  const int64_t n = static_cast<int64_t>(entries_.size());
  std::string text = absl::StrFormat("%s %s: %d frames, %s, depth %d/%d (%g units/m), ground truth %d/%d",
                                     format_name_, path_, n, DescribeCalibration(calibration_), with_depth, n,
                                     depth_format_.units_per_meter, with_pose, n);
  if (!extra_description_.empty()) absl::StrAppend(&text, ", ", extra_description_);
  return text;
}

}  // namespace hislam
