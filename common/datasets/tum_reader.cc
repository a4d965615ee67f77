#include "common/datasets/tum_reader.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <iterator>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/datasets/frame_list_reader.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

struct TimedFile {
  int64_t timestamp_ns = 0;
  std::string path;  // relative to the sequence folder, as listed
  int line = 0;
};

// Reads rgb.txt / depth.txt: one `timestamp path` per data line, timestamps strictly increasing.
absl::StatusOr<std::vector<TimedFile>> ReadTimedFileList(const std::string& list_path) {
  ASSIGN_OR_RETURN(const std::vector<TextLine> lines, ReadDataLines(list_path));
  std::vector<TimedFile> files;
  files.reserve(lines.size());
  for (const TextLine& line : lines) {
    const std::vector<std::string> fields = SplitFields(line.text);
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(absl::StrCat(
          list_path, ":", line.number, ": expected 'timestamp filename', got '", line.text, "'"));
    }
    auto timestamp = ParseSecondsToNanoseconds(fields[0]);
    if (!timestamp.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(list_path, ":", line.number, ": bad timestamp: ", timestamp.status().message()));
    }
    if (!files.empty() && *timestamp <= files.back().timestamp_ns) {
      return absl::InvalidArgumentError(absl::StrCat(list_path, ":", line.number, ": timestamp ", fields[0],
                                                     " is not after the previous line's (line ",
                                                     files.back().line, ")"));
    }
    files.push_back({*timestamp, fields[1], line.number});
  }
  return files;
}

// Index of the element of sorted `times` nearest to t, when within max_dt_ns; nullopt otherwise.
std::optional<size_t> NearestWithin(const std::vector<int64_t>& times, int64_t t, int64_t max_dt_ns) {
  if (times.empty()) return std::nullopt;
  const auto after = std::lower_bound(times.begin(), times.end(), t);
  size_t best = times.size();
  int64_t best_dt = 0;
  auto consider = [&](std::vector<int64_t>::const_iterator it) {
    const int64_t dt = std::abs(*it - t);
    if (best == times.size() || dt < best_dt) {
      best = static_cast<size_t>(it - times.begin());
      best_dt = dt;
    }
  };
  if (after != times.end()) consider(after);
  if (after != times.begin()) consider(std::prev(after));
  if (best_dt > max_dt_ns) return std::nullopt;
  return best;
}

CalibrationLine MakeCalibration(double fx, double fy, double cx, double cy,
                                RadialTangentialDistortion d = {}) {
  CalibrationLine line;
  line.intrinsics = {fx, fy, cx, cy};
  line.distortion = d;
  return line;
}

}  // namespace

std::optional<CalibrationLine> TumCalibrationFromName(const std::string& folder_name) {
  const std::string name = absl::AsciiStrToLower(folder_name);
  for (size_t i = 0; i < name.size(); ++i) {
    if (i > 0 && std::isalpha(static_cast<unsigned char>(name[i - 1]))) continue;  // "fr" must start a word
    size_t digit = std::string::npos;
    if (name.compare(i, 8, "freiburg") == 0) {
      digit = i + 8;
    } else if (name.compare(i, 2, "fr") == 0) {
      digit = i + 2;
    }
    if (digit >= name.size()) continue;
    if (digit + 1 < name.size() && std::isdigit(static_cast<unsigned char>(name[digit + 1]))) continue;
    // Published calibrations of the three Kinects (TUM RGB-D "file formats" page); the fr1 colour camera is
    // the only one with notable distortion.
    switch (name[digit]) {
      case '1':
        return MakeCalibration(517.3, 516.5, 318.6, 255.3, {0.2624, -0.9531, -0.0054, 0.0026, 1.1633});
      case '2':
        return MakeCalibration(520.9, 521.0, 325.1, 249.7);
      case '3':
        return MakeCalibration(535.4, 539.2, 320.1, 247.6);
      default:
        break;
    }
  }
  return std::nullopt;
}

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenTumDataset(const std::string& folder,
                                                              const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(RequireDirectory(folder, "TUM RGB-D sequence folder"));

  std::string calibration_source;
  ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration,
                   ResolveCalibration(options, JoinPath(folder, "calib.txt")));
  if (calibration.has_value()) {
    calibration_source = options.calibration_path.empty() ? "calib.txt" : options.calibration_path;
  } else {
    calibration = TumCalibrationFromName(FileName(folder));
    if (!calibration.has_value()) {
      return absl::InvalidArgumentError(absl::StrCat(
          folder,
          ": cannot tell the TUM camera: no calib.txt in the folder and its name names none of freiburg1/2/3 "
          "(fr1/2/3); pass a calibration file `fx fy cx cy [k1 k2 p1 p2 [k3]]` (--calib)"));
    }
    calibration_source = "TUM defaults for the folder name";
  }

  const std::string rgb_list = JoinPath(folder, "rgb.txt");
  ASSIGN_OR_RETURN(const std::vector<TimedFile> rgb_files, ReadTimedFileList(rgb_list));

  const int64_t max_dt_ns = std::llround(options.max_association_dt_s * 1e9);
  std::vector<TimedFile> depth_files;
  std::vector<int64_t> depth_times;
  const std::string depth_list = JoinPath(folder, "depth.txt");
  if (options.load_depth && IsRegularFile(depth_list)) {
    ASSIGN_OR_RETURN(depth_files, ReadTimedFileList(depth_list));
    for (const TimedFile& file : depth_files) depth_times.push_back(file.timestamp_ns);
  }
  Trajectory ground_truth;
  std::vector<int64_t> ground_truth_times;
  const std::string ground_truth_path = JoinPath(folder, "groundtruth.txt");
  if (options.load_ground_truth && IsRegularFile(ground_truth_path)) {
    ASSIGN_OR_RETURN(ground_truth, ReadTumTrajectory(ground_truth_path));
    std::stable_sort(
        ground_truth.begin(), ground_truth.end(),
        [](const StampedPose& a, const StampedPose& b) { return a.timestamp_ns < b.timestamp_ns; });
    for (const StampedPose& pose : ground_truth) ground_truth_times.push_back(pose.timestamp_ns);
  }

  std::vector<FrameListEntry> entries;
  for (const int64_t i : SelectFrames(static_cast<int64_t>(rgb_files.size()), options)) {
    const TimedFile& rgb = rgb_files[i];
    FrameListEntry entry;
    entry.index = i;
    entry.timestamp_ns = rgb.timestamp_ns;
    entry.rgb_path = JoinPath(folder, rgb.path);
    if (!IsRegularFile(entry.rgb_path)) {
      return absl::NotFoundError(
          absl::StrCat(rgb_list, ":", rgb.line, ": image ", entry.rgb_path, " not found"));
    }
    if (const auto d = NearestWithin(depth_times, rgb.timestamp_ns, max_dt_ns); d.has_value()) {
      const TimedFile& depth = depth_files[*d];
      entry.depth_path = JoinPath(folder, depth.path);
      if (!IsRegularFile(*entry.depth_path)) {
        return absl::NotFoundError(
            absl::StrCat(depth_list, ":", depth.line, ": depth image ", *entry.depth_path, " not found"));
      }
    }
    if (const auto g = NearestWithin(ground_truth_times, rgb.timestamp_ns, max_dt_ns); g.has_value()) {
      entry.world_from_camera = ground_truth[*g].world_from_camera;
    }
    entries.push_back(std::move(entry));
  }

  FrameListDepthFormat depth_format;
  depth_format.units_per_meter =
      options.depth_units_per_meter > 0.0 ? options.depth_units_per_meter : kTumDepthUnitsPerMeter;
  ASSIGN_OR_RETURN(
      std::unique_ptr<FrameListReader> reader,
      FrameListReader::Create("TUM RGB-D", folder, std::move(entries), *calibration, depth_format,
                              absl::StrFormat("intrinsics from %s, association gap %g s", calibration_source,
                                              options.max_association_dt_s)));
  return std::unique_ptr<DatasetReader>(std::move(reader));
}

}  // namespace hislam
