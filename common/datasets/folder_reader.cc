#include "common/datasets/folder_reader.h"

#include <algorithm>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/datasets/frame_list_reader.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

const std::vector<std::string>& ImageExtensions() {
  static const std::vector<std::string>* extensions = new std::vector<std::string>{".png", ".jpg", ".jpeg"};
  return *extensions;
}

struct NamedImage {
  std::string name;
  int64_t timestamp_ns = 0;
  int64_t sort_key = 0;
};

}  // namespace

absl::StatusOr<std::string> FindImageFolder(const std::string& folder) {
  RETURN_IF_ERROR(RequireDirectory(folder, "image folder"));
  for (const std::string& candidate : {folder, JoinPath(folder, "image"), JoinPath(folder, "rgb")}) {
    if (!IsDirectory(candidate)) continue;
    ASSIGN_OR_RETURN(const std::vector<std::string> names, ListFiles(candidate, ImageExtensions()));
    if (!names.empty()) return candidate;
  }
  return absl::NotFoundError(
      absl::StrCat(folder, ": no .png/.jpg/.jpeg images in the folder or its image/ or rgb/ subfolder"));
}

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenImageFolderDataset(const std::string& folder,
                                                                      const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const std::string image_folder, FindImageFolder(folder));

  ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration,
                   ResolveCalibration(options, JoinPath(folder, "calib.txt")));
  if (!calibration.has_value() && image_folder != folder) {
    ASSIGN_OR_RETURN(calibration, ResolveCalibration(options, JoinPath(image_folder, "calib.txt")));
  }
  if (!calibration.has_value()) {
    return absl::NotFoundError(
        absl::StrCat(folder,
                     ": no calib.txt for the image folder; write one with "
                     "`fx fy cx cy [k1 k2 p1 p2 [k3]]` or pass a calibration file (--calib)"));
  }

  ASSIGN_OR_RETURN(const std::vector<std::string> names, ListFiles(image_folder, ImageExtensions()));
  std::vector<NamedImage> images;
  bool all_seconds = true;
  bool all_integers = true;
  for (const std::string& name : names) {
    NamedImage image;
    image.name = name;
    const std::string stem = FileStem(name);
    if (const std::optional<int64_t> number = ParseFrameNumber(stem); number.has_value()) {
      image.sort_key = *number;
      image.timestamp_ns = TimestampFromIndex(*number, options.fps);
      all_seconds = false;
    } else {
      all_integers = false;
      const absl::StatusOr<int64_t> seconds = ParseSecondsToNanoseconds(stem);
      if (seconds.ok() && stem.find('.') != std::string::npos) {
        image.sort_key = image.timestamp_ns = *seconds;
      } else {
        all_seconds = false;
      }
    }
    images.push_back(std::move(image));
  }
  std::string naming;
  if (all_seconds || all_integers) {
    std::stable_sort(images.begin(), images.end(),
                     [](const NamedImage& a, const NamedImage& b) { return a.sort_key < b.sort_key; });
    for (size_t i = 1; i < images.size(); ++i) {
      if (images[i].sort_key == images[i - 1].sort_key) {
        return absl::InvalidArgumentError(absl::StrCat(JoinPath(image_folder, images[i].name),
                                                       ": same timestamp / frame number as ",
                                                       images[i - 1].name));
      }
    }
    naming = all_seconds
                 ? "timestamps from file names (seconds)"
                 : absl::StrFormat("frame numbers from file names, timestamps N / %g fps", options.fps);
  } else {
    // ListFiles sorted by name already.
    for (size_t i = 0; i < images.size(); ++i) images[i].timestamp_ns = TimestampFromIndex(i, options.fps);
    naming = absl::StrFormat("ordered by name, timestamps index / %g fps", options.fps);
  }

  const std::string depth_folder = JoinPath(folder, "depth");
  const bool use_depth = options.load_depth && IsDirectory(depth_folder);
  std::vector<FrameListEntry> entries;
  for (const int64_t i : SelectFrames(static_cast<int64_t>(images.size()), options)) {
    FrameListEntry entry;
    entry.index = i;
    entry.timestamp_ns = images[i].timestamp_ns;
    entry.rgb_path = JoinPath(image_folder, images[i].name);
    if (use_depth) {
      const std::string depth_path = JoinPath(depth_folder, FileStem(images[i].name) + ".png");
      RETURN_IF_ERROR(RequireFile(depth_path, absl::StrCat("depth image for ", entry.rgb_path)));
      entry.depth_path = depth_path;
    }
    entries.push_back(std::move(entry));
  }

  FrameListDepthFormat depth_format;
  depth_format.units_per_meter =
      options.depth_units_per_meter > 0.0 ? options.depth_units_per_meter : kFolderDepthUnitsPerMeter;
  ASSIGN_OR_RETURN(std::unique_ptr<FrameListReader> reader,
                   FrameListReader::Create("image folder", folder, std::move(entries), *calibration,
                                           depth_format, naming));
  return std::unique_ptr<DatasetReader>(std::move(reader));
}

}  // namespace hislam
