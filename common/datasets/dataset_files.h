// File-level helpers shared by the dataset readers: text files with line numbers, strict number parsing,
// calibration and 4x4 matrix files, pose validation, folder listings and frame selection. Every error names
// the file (and line where there is one).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/camera/pinhole_camera.h"
#include "common/datasets/dataset_reader.h"
#include "common/geometry/se3.h"

namespace hislam {

// A non-empty line of a text file that is not a comment ('#'), with its 1-based line number.
struct TextLine {
  int number = 0;
  std::string text;
};

// All data lines of a text file (trailing '\r' removed). NotFound when the file does not exist.
absl::StatusOr<std::vector<TextLine>> ReadDataLines(const std::string& path);

// Splits on spaces, tabs and commas, dropping empty fields.
std::vector<std::string> SplitFields(absl::string_view line);

// Parses a whole token as a double ("-inf", "nan" included: callers decide about finiteness). The error
// reads "<where>: '<token>' is not a number".
absl::StatusOr<double> ParseNumber(absl::string_view token, absl::string_view where);

// Reads a calib.txt: exactly one data line `fx fy cx cy [k1 k2 p1 p2 [k3]]` (ParseCalibrationLine).
absl::StatusOr<CalibrationLine> ReadCalibrationFile(const std::string& path);

// Reads 16 numbers as a row-major 4x4 matrix (ScanNet pose/*.txt and intrinsic/*.txt: four rows of four;
// any line layout is accepted as long as there are 16 numbers). Non-finite entries are returned as they are.
absl::StatusOr<Eigen::Matrix4d> ReadMatrix4File(const std::string& path);

// A camera-to-world 4x4 as a pose, after checking that it is finite, that its last row is (0 0 0 1) and its
// upper-left block a rotation (orthonormal to 1e-3, det +1). The rotation is re-orthonormalised (nearest
// rotation, by SVD) so that printed matrices with few digits still give exact unit quaternions.
// `where` prefixes the error ("traj.txt:12").
absl::StatusOr<Se3d> PoseFromMatrix(const Eigen::Matrix4d& world_from_camera, absl::string_view where);

bool IsDirectory(const std::string& path);
bool IsRegularFile(const std::string& path);
std::string JoinPath(const std::string& folder, const std::string& name);
std::string FileName(const std::string& path);        // last component, trailing '/' ignored
std::string FileStem(const std::string& name);        // file name without its last extension
std::string LowerExtension(const std::string& name);  // ".jpg" for "a.JPG", "" for none

// Names (not paths) of the regular files in `folder` whose lower-case extension is one of `extensions`
// (".png"), sorted lexicographically. NotFound when the folder does not exist.
absl::StatusOr<std::vector<std::string>> ListFiles(const std::string& folder,
                                                   const std::vector<std::string>& extensions);

// Returns the folder or an error naming it (NotFound when absent, InvalidArgument when not a folder).
absl::Status RequireDirectory(const std::string& path, absl::string_view what);
absl::Status RequireFile(const std::string& path, absl::string_view what);

// Parses a string of decimal digits only ("000123") as a non-negative integer; nullopt otherwise.
std::optional<int64_t> ParseFrameNumber(absl::string_view text);

// round(index * 1e9 / fps), for datasets without timestamps.
int64_t TimestampFromIndex(int64_t index, double fps);

// Positions 0, stride, 2 stride, ... below `count`, at most max_frames of them (options already validated).
std::vector<int64_t> SelectFrames(int64_t count, const DatasetOptions& options);

// The calibration line a reader uses: DatasetOptions::calibration_path when set, else `dataset_calib_path`
// when that file exists, else nullopt (the reader then falls back to its format's default or fails).
absl::StatusOr<std::optional<CalibrationLine>> ResolveCalibration(const DatasetOptions& options,
                                                                  const std::string& dataset_calib_path);

// "fx=535.4 fy=539.2 cx=320.1 cy=247.6 [k1=..]" for Describe().
std::string DescribeCalibration(const CameraCalibration& calibration);

}  // namespace hislam
