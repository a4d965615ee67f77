// TUM trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw`, world-from-camera, seconds.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/io/trajectory.h"

namespace hislam {

// Converts a decimal seconds string ("1341847980.722988", "1.5e-3") to integer nanoseconds exactly where
// the string has at most 9 fractional digits.
absl::StatusOr<int64_t> ParseSecondsToNanoseconds(const std::string& text);
std::string FormatNanosecondsAsSeconds(int64_t timestamp_ns);  // "%d.%09d"

// Skips empty lines and lines starting with '#'; accepts spaces, tabs or commas between values. Errors
// carry "path:line". Quaternions are normalised; a zero or non-finite value is an error.
absl::StatusOr<Trajectory> ReadTumTrajectory(const std::string& path);
absl::Status WriteTumTrajectory(const std::string& path, const Trajectory& trajectory);

// Redwood / Open3D `.log` trajectories (Augmented ICL-NUIM, Redwood): per pose a header line whose first
// value is the frame index N, then the 4x4 world-from-camera matrix in four rows. Timestamps are N / fps (as
// the image-folder reader assigns them to frames numbered N). The rotation block is orthonormalised (the
// files carry about 6 digits); a bad block is an error naming path:line.
absl::StatusOr<Trajectory> ReadRedwoodLogTrajectory(const std::string& path, double fps);

}  // namespace hislam
