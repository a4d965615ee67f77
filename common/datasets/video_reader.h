// Video files through OpenCV's VideoCapture (whatever its backends decode: .mp4, .avi, .mkv, ...).
//
// Only built when OpenCV is found (HISLAM_WITH_OPENCV): hislam_datasets then defines HISLAM_HAVE_OPENCV for
// its users, and CreateDatasetReader("video", ...) reports UnimplementedError otherwise.
//
// Frames are converted BGR -> RGB. Timestamps come from the container (CAP_PROP_POS_MSEC of the frame just
// decoded); where it reports none, or a time not after the previous frame's, index / fps is used instead
// (fps from the container, else DatasetOptions::fps), kept strictly increasing. NumFrames() is the
// container's frame count (after stride / max_frames) when it reports one, which for some formats is an
// estimate; a stream that ends (or stops decoding) early simply ends. Intrinsics:
// DatasetOptions::calibration_path, else calib.txt next to the video, else an error. No depth or ground
// truth. A path `camera:<index>` opens that camera (OpenCV's device index) instead of a file; it needs
// DatasetOptions::calibration_path and runs until the camera stops delivering frames.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenVideoDataset(const std::string& path,
                                                                const DatasetOptions& options);

}  // namespace hislam
