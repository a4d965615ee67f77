// TUM RGB-D sequences (Sturm et al., IROS 2012): rgb.txt, optional depth.txt and groundtruth.txt in the
// sequence folder, lists of `timestamp path` relative to it; depth PNGs at 5000 units per metre.
//
// Association: every rgb.txt frame is a frame of the sequence. It gets the depth image and the ground-truth
// pose whose timestamps are nearest to its own, each only when within DatasetOptions::max_association_dt_s
// (inclusive). Like TUM's associate.py this takes the nearest sample rather than interpolating poses; unlike
// it, a depth image may serve two rgb frames (it never happens at TUM's matched 30 Hz streams) and no rgb
// frame is dropped for lack of depth.
//
// Intrinsics, first match wins: DatasetOptions::calibration_path; calib.txt in the folder; the published
// calibration of the camera named in the folder name ("freiburg1" or "fr1" etc. as a word, e.g.
// rgbd_dataset_freiburg1_desk or tum_fr3_long_office); otherwise an error asking for a calibration file.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

inline constexpr double kTumDepthUnitsPerMeter = 5000.0;

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenTumDataset(const std::string& folder,
                                                              const DatasetOptions& options);

// The published intrinsics of TUM's camera 1, 2 or 3 when `folder_name` (the sequence folder's own name)
// names one as "freiburgN" or "frN" (N followed by a non-digit or the end); nullopt otherwise.
std::optional<CalibrationLine> TumCalibrationFromName(const std::string& folder_name);

}  // namespace hislam
