// ScanNet scenes as exported from .sens files: color/N.jpg, depth/N.png (1000 units per metre), pose/N.txt
// (4x4 camera-to-world) and intrinsic/intrinsic_color.txt (4x4, K in the upper-left 3x3). Frames are
// ordered by their number N (numerically: 9 before 10); timestamps are N / DatasetOptions::fps (ScanNet
// records at 30 Hz and stores no timestamps).
//
// Depth is usually 640x480 while colour is 1296x968: it is resampled to the colour size by nearest
// neighbour so that Frame::depth always matches Frame::rgb. This ignores the small offset between the depth
// and colour cameras' intrinsics (intrinsic_depth.txt), as the usual ScanNet SLAM loaders do.
//
// A pose file holding non-finite numbers (ScanNet writes -inf where its tracking failed) means "no ground
// truth for this frame", not an error; a finite matrix that is not a rigid transform is an error. Without a
// pose/ folder no frame has ground truth; with one, every frame needs its pose file.
//
// Intrinsics: DatasetOptions::calibration_path, else intrinsic/intrinsic_color.txt (required then).
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

inline constexpr double kScanNetDepthUnitsPerMeter = 1000.0;

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenScanNetDataset(const std::string& folder,
                                                                  const DatasetOptions& options);

}  // namespace hislam
