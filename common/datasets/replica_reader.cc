#include "common/datasets/replica_reader.h"

#include <map>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/datasets/frame_list_reader.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

// The renders' fixed pinhole camera (iMAP / NICE-SLAM configs for Replica at 1200x680).
CalibrationLine DefaultReplicaCalibration() {
  CalibrationLine line;
  line.intrinsics = {600.0, 600.0, 599.5, 339.5};
  return line;
}

// Frame number -> file name for names `<prefix><digits><ext>` with ext in `extensions`.
absl::StatusOr<std::map<int64_t, std::string>> NumberedFiles(const std::vector<std::string>& names,
                                                             const std::string& prefix,
                                                             const std::vector<std::string>& extensions,
                                                             const std::string& folder) {
  std::map<int64_t, std::string> numbered;
  for (const std::string& name : names) {
    if (!absl::StartsWith(name, prefix)) continue;
    const std::string extension = LowerExtension(name);
    bool wanted = false;
    for (const std::string& e : extensions) wanted |= (e == extension);
    if (!wanted) continue;
    const std::optional<int64_t> number = ParseFrameNumber(FileStem(name).substr(prefix.size()));
    if (!number.has_value()) continue;
    const auto [it, inserted] = numbered.emplace(*number, name);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(JoinPath(folder, name), ": frame ", *number, " also stored as ", it->second));
    }
  }
  return numbered;
}

// traj.txt: one 4x4 camera-to-world matrix per line, 16 numbers, row-major.
absl::StatusOr<std::vector<Se3d>> ReadReplicaTrajectory(const std::string& path) {
  ASSIGN_OR_RETURN(const std::vector<TextLine> lines, ReadDataLines(path));
  std::vector<Se3d> poses;
  poses.reserve(lines.size());
  for (const TextLine& line : lines) {
    const std::string where = absl::StrCat(path, ":", line.number);
    const std::vector<std::string> fields = SplitFields(line.text);
    if (fields.size() != 16) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": expected 16 numbers (row-major 4x4 camera-to-world), got ", fields.size()));
    }
    Eigen::Matrix4d matrix;
    for (int k = 0; k < 16; ++k) {
      ASSIGN_OR_RETURN(matrix(k / 4, k % 4), ParseNumber(fields[k], where));
    }
    ASSIGN_OR_RETURN(const Se3d pose, PoseFromMatrix(matrix, where));
    poses.push_back(pose);
  }
  return poses;
}

}  // namespace

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenReplicaDataset(const std::string& folder,
                                                                  const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(RequireDirectory(folder, "Replica folder"));
  const std::string results = JoinPath(folder, "results");
  RETURN_IF_ERROR(RequireDirectory(results, "Replica results folder"));

  ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration,
                   ResolveCalibration(options, JoinPath(folder, "calib.txt")));
  const bool default_calibration = !calibration.has_value();
  if (default_calibration) calibration = DefaultReplicaCalibration();

  ASSIGN_OR_RETURN(const std::vector<std::string> names, ListFiles(results, {".jpg", ".jpeg", ".png"}));
  ASSIGN_OR_RETURN(const auto frames, NumberedFiles(names, "frame", {".jpg", ".jpeg", ".png"}, results));
  ASSIGN_OR_RETURN(const auto depths, NumberedFiles(names, "depth", {".png"}, results));
  if (frames.empty()) {
    return absl::NotFoundError(absl::StrCat(results, ": no frameNNNNNN.jpg images"));
  }
  const int64_t count = static_cast<int64_t>(frames.size());
  {
    int64_t expected = 0;
    for (const auto& [number, name] : frames) {
      if (number != expected) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: frame %d is missing (next is %s): Replica frames must be numbered 0..N-1 to "
                            "match traj.txt lines",
                            results, expected, name));
      }
      ++expected;
    }
  }

  // Timestamps and ground truth.
  std::vector<int64_t> timestamps(count);
  for (int64_t i = 0; i < count; ++i) timestamps[i] = TimestampFromIndex(i, options.fps);
  std::string timestamp_source = absl::StrFormat("timestamps index / %g fps", options.fps);
  std::vector<Se3d> poses;
  const std::string tum_path = JoinPath(folder, "groundtruth.txt");
  const std::string traj_path = JoinPath(folder, "traj.txt");
  const bool has_traj = IsRegularFile(traj_path);
  if (IsRegularFile(tum_path)) {
    ASSIGN_OR_RETURN(const Trajectory stamped, ReadTumTrajectory(tum_path));
    if (static_cast<int64_t>(stamped.size()) != count) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: has %d poses but %s has %d frames", tum_path, stamped.size(), results, count));
    }
    for (int64_t i = 0; i < count; ++i) timestamps[i] = stamped[i].timestamp_ns;
    timestamp_source = "timestamps from groundtruth.txt";
    if (options.load_ground_truth && !has_traj) {
      for (const StampedPose& pose : stamped) poses.push_back(pose.world_from_camera);
    }
  }
  if (options.load_ground_truth && has_traj) {
    ASSIGN_OR_RETURN(poses, ReadReplicaTrajectory(traj_path));
    if (static_cast<int64_t>(poses.size()) != count) {
      return absl::InvalidArgumentError(absl::StrFormat("%s: has %d poses but %s has %d frames (truncated?)",
                                                        traj_path, poses.size(), results, count));
    }
  }

  std::vector<FrameListEntry> entries;
  for (const int64_t i : SelectFrames(count, options)) {
    FrameListEntry entry;
    entry.index = i;
    entry.timestamp_ns = timestamps[i];
    entry.rgb_path = JoinPath(results, frames.at(i));
    if (options.load_depth && !depths.empty()) {
      const auto depth = depths.find(i);
      if (depth == depths.end()) {
        return absl::NotFoundError(
            absl::StrFormat("%s: no depth image for %s (expected depth%06d.png)", results, frames.at(i), i));
      }
      entry.depth_path = JoinPath(results, depth->second);
    }
    if (!poses.empty()) entry.world_from_camera = poses[i];
    entries.push_back(std::move(entry));
  }

  FrameListDepthFormat depth_format;
  depth_format.units_per_meter =
      options.depth_units_per_meter > 0.0 ? options.depth_units_per_meter : kReplicaDepthUnitsPerMeter;
  ASSIGN_OR_RETURN(std::unique_ptr<FrameListReader> reader,
                   FrameListReader::Create("Replica", folder, std::move(entries), *calibration, depth_format,
                                           absl::StrCat(default_calibration ? "default Replica intrinsics"
                                                                            : "intrinsics from file",
                                                        ", ", timestamp_source)));
  return std::unique_ptr<DatasetReader>(std::move(reader));
}

}  // namespace hislam
