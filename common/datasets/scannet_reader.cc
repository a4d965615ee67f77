#include "common/datasets/scannet_reader.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/datasets/frame_list_reader.h"

namespace hislam {
namespace {

absl::StatusOr<CalibrationLine> ReadScanNetIntrinsics(const std::string& path) {
  ASSIGN_OR_RETURN(const Eigen::Matrix4d k, ReadMatrix4File(path));
  if (!k.allFinite())
    return absl::InvalidArgumentError(absl::StrCat(path, ": intrinsics have non-finite entries"));
  if (!(k(0, 0) > 0.0) || !(k(1, 1) > 0.0) || k(0, 1) != 0.0 || k(1, 0) != 0.0 || k(2, 0) != 0.0 ||
      k(2, 1) != 0.0 || k(2, 2) != 1.0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: expected a pinhole K = [fx 0 cx; 0 fy cy; 0 0 1] in the upper-left 3x3, got [%g %g %g; %g %g "
        "%g; %g %g %g]",
        path, k(0, 0), k(0, 1), k(0, 2), k(1, 0), k(1, 1), k(1, 2), k(2, 0), k(2, 1), k(2, 2)));
  }
  CalibrationLine line;
  line.intrinsics = {k(0, 0), k(1, 1), k(0, 2), k(1, 2)};
  return line;
}

}  // namespace

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenScanNetDataset(const std::string& folder,
                                                                  const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(RequireDirectory(folder, "ScanNet scene folder"));
  const std::string color_folder = JoinPath(folder, "color");
  RETURN_IF_ERROR(RequireDirectory(color_folder, "ScanNet color folder"));

  ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration, ResolveCalibration(options, ""));
  if (!calibration.has_value()) {
    const std::string intrinsics_path = JoinPath(folder, "intrinsic/intrinsic_color.txt");
    RETURN_IF_ERROR(RequireFile(intrinsics_path, "ScanNet colour intrinsics"));
    ASSIGN_OR_RETURN(calibration, ReadScanNetIntrinsics(intrinsics_path));
  }

  ASSIGN_OR_RETURN(const std::vector<std::string> names, ListFiles(color_folder, {".jpg", ".jpeg", ".png"}));
  std::vector<std::pair<int64_t, std::string>> numbered;
  for (const std::string& name : names) {
    const std::optional<int64_t> number = ParseFrameNumber(FileStem(name));
    if (!number.has_value()) continue;  // not a frame (ScanNet folders hold nothing else, but be lenient)
    numbered.emplace_back(*number, name);
  }
  std::sort(numbered.begin(), numbered.end());
  for (size_t i = 1; i < numbered.size(); ++i) {
    if (numbered[i].first == numbered[i - 1].first) {
      return absl::InvalidArgumentError(absl::StrCat(JoinPath(color_folder, numbered[i].second), ": frame ",
                                                     numbered[i].first, " also stored as ",
                                                     numbered[i - 1].second));
    }
  }
  if (numbered.empty()) return absl::NotFoundError(absl::StrCat(color_folder, ": no N.jpg colour images"));

  const std::string depth_folder = JoinPath(folder, "depth");
  const std::string pose_folder = JoinPath(folder, "pose");
  const bool use_depth = options.load_depth && IsDirectory(depth_folder);
  const bool use_poses = options.load_ground_truth && IsDirectory(pose_folder);

  std::vector<FrameListEntry> entries;
  int64_t invalid_poses = 0;
  for (const int64_t i : SelectFrames(static_cast<int64_t>(numbered.size()), options)) {
    const auto& [number, name] = numbered[i];
    FrameListEntry entry;
    entry.index = i;
    entry.timestamp_ns = TimestampFromIndex(number, options.fps);
    entry.rgb_path = JoinPath(color_folder, name);
    if (use_depth) {
      const std::string depth_path = JoinPath(depth_folder, absl::StrCat(number, ".png"));
      RETURN_IF_ERROR(RequireFile(depth_path, absl::StrCat("depth image for ", entry.rgb_path)));
      entry.depth_path = depth_path;
    }
    if (use_poses) {
      const std::string pose_path = JoinPath(pose_folder, absl::StrCat(number, ".txt"));
      ASSIGN_OR_RETURN(const Eigen::Matrix4d matrix, ReadMatrix4File(pose_path));
      if (matrix.allFinite()) {
        ASSIGN_OR_RETURN(entry.world_from_camera, PoseFromMatrix(matrix, pose_path));
      } else {
        ++invalid_poses;  // ScanNet's marker for a frame its own tracking lost
      }
    }
    entries.push_back(std::move(entry));
  }

  FrameListDepthFormat depth_format;
  depth_format.units_per_meter =
      options.depth_units_per_meter > 0.0 ? options.depth_units_per_meter : kScanNetDepthUnitsPerMeter;
  depth_format.resize_to_rgb = true;
  ASSIGN_OR_RETURN(
      std::unique_ptr<FrameListReader> reader,
      FrameListReader::Create("ScanNet", folder, std::move(entries), *calibration, depth_format,
                              absl::StrFormat("%d invalid (non-finite) poses, timestamps N / %g fps",
                                              invalid_poses, options.fps)));
  return std::unique_ptr<DatasetReader>(std::move(reader));
}

}  // namespace hislam
