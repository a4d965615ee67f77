// Replica as rendered for iMAP / NICE-SLAM: results/frameNNNNNN.jpg (or .png), results/depthNNNNNN.png at
// 6553.5 units per metre, traj.txt with one row-major 4x4 camera-to-world matrix (16 numbers) per line, line
// i for frame i. Frames must be numbered 0..N-1 without gaps, so that traj.txt lines match them.
//
// Intrinsics: DatasetOptions::calibration_path, else calib.txt in the folder, else the renders' fixed
// camera (fx = fy = 600, cx 599.5, cy 339.5; the size comes from the first image, 1200x680 for Replica).
// Timestamps: when groundtruth.txt (TUM format, one line per frame, as common/synth writes) exists its
// timestamps are used, else index / DatasetOptions::fps. Poses come from traj.txt, or from groundtruth.txt
// when there is no traj.txt; with neither the frames have no ground truth.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

inline constexpr double kReplicaDepthUnitsPerMeter = 6553.5;

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenReplicaDataset(const std::string& folder,
                                                                  const DatasetOptions& options);

}  // namespace hislam
