// A folder of images plus a calib.txt (`fx fy cx cy [k1 k2 p1 p2 [k3]]`).
//
// Images: the .png / .jpg / .jpeg files of the folder itself, or, when it has none, of its image/ or rgb/
// subfolder (first that has images). Order and timestamps depend on the file names (stems):
//   - every stem a decimal number with a fraction ("1341847980.722988", TUM style): seconds, ordered by time;
//   - every stem an integer ("00042", "42"): a frame number N, ordered numerically, timestamp N / fps;
//   - otherwise: ordered by name, timestamp = position / fps (DatasetOptions::fps).
// Depth (optional): when the folder has a depth/ subfolder (and load_depth), each image needs
// depth/<stem>.png, read at DatasetOptions::depth_units_per_meter (default 1000 units per metre, as ICL-NUIM
// and Redwood). No ground truth is read. Intrinsics: DatasetOptions::calibration_path, else calib.txt in the
// folder, else in the image subfolder, else an error.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

inline constexpr double kFolderDepthUnitsPerMeter = 1000.0;

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenImageFolderDataset(const std::string& folder,
                                                                      const DatasetOptions& options);

// The folder holding the images of an image-folder dataset (the folder itself, image/ or rgb/); NotFound when
// none of them holds any. Used by the factory's format detection too.
absl::StatusOr<std::string> FindImageFolder(const std::string& folder);

}  // namespace hislam
