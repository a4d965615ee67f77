#include "common/datasets/dataset_files.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace hislam {
namespace {

namespace fs = std::filesystem;

// Loose enough for matrices printed with 6 decimals (ScanNet), tight enough to reject a scaled matrix.
constexpr double kRotationTolerance = 1e-3;

}  // namespace

absl::StatusOr<std::vector<TextLine>> ReadDataLines(const std::string& path) {
  std::error_code error;
  if (!fs::exists(path, error)) return absl::NotFoundError(absl::StrCat(path, ": file not found"));
  if (fs::is_directory(path, error)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a folder, expected a text file"));
  }
  std::ifstream stream(path);
  if (!stream) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for reading"));
  std::vector<TextLine> lines;
  std::string text;
  int number = 0;
  while (std::getline(stream, text)) {
    ++number;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const absl::string_view stripped = absl::StripAsciiWhitespace(text);
    if (stripped.empty() || stripped.front() == '#') continue;
    lines.push_back({number, std::string(stripped)});
  }
  if (stream.bad()) return absl::DataLossError(absl::StrCat(path, ":", number, ": read error"));
  return lines;
}

std::vector<std::string> SplitFields(absl::string_view line) {
  return absl::StrSplit(line, absl::ByAnyChar(" \t,"), absl::SkipEmpty());
}

absl::StatusOr<double> ParseNumber(absl::string_view token, absl::string_view where) {
  absl::string_view digits = token;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);  // from_chars rejects a leading '+'
  double value = 0.0;
  const char* end = digits.data() + digits.size();
  const auto [ptr, error] = std::from_chars(digits.data(), end, value);
  if (digits.empty() || error != std::errc() || ptr != end) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": '", token, "' is not a number"));
  }
  return value;
}

absl::StatusOr<CalibrationLine> ReadCalibrationFile(const std::string& path) {
  auto lines = ReadDataLines(path);
  if (!lines.ok()) return lines.status();
  if (lines->empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": no calibration line, expected 'fx fy cx cy [k1 k2 p1 p2 [k3]]'"));
  }
  if (lines->size() > 1) {
    return absl::InvalidArgumentError(absl::StrCat(path, ":", (*lines)[1].number,
                                                   ": more than one calibration line (only one camera is "
                                                   "supported; comment lines start with '#')"));
  }
  auto parsed = ParseCalibrationLine((*lines)[0].text);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ":", (*lines)[0].number, ": ", parsed.status().message()));
  }
  return *parsed;
}

absl::StatusOr<Eigen::Matrix4d> ReadMatrix4File(const std::string& path) {
  auto lines = ReadDataLines(path);
  if (!lines.ok()) return lines.status();
  std::vector<double> values;
  for (const TextLine& line : *lines) {
    for (const std::string& field : SplitFields(line.text)) {
      auto value = ParseNumber(field, absl::StrCat(path, ":", line.number));
      if (!value.ok()) return value.status();
      values.push_back(*value);
    }
  }
  if (values.size() != 16) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": expected 16 numbers (a 4x4 matrix), got ", values.size()));
  }
  Eigen::Matrix4d matrix;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) matrix(r, c) = values[r * 4 + c];
  }
  return matrix;
}

absl::StatusOr<Se3d> PoseFromMatrix(const Eigen::Matrix4d& world_from_camera, absl::string_view where) {
  if (!world_from_camera.allFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": pose has non-finite entries"));
  }
  const Eigen::RowVector4d last_row = world_from_camera.row(3);
  if ((last_row - Eigen::RowVector4d(0.0, 0.0, 0.0, 1.0)).cwiseAbs().maxCoeff() > kRotationTolerance) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: pose's last row is (%g %g %g %g), expected (0 0 0 1)", where, last_row(0),
                        last_row(1), last_row(2), last_row(3)));
  }
  const Eigen::Matrix3d rotation = world_from_camera.topLeftCorner<3, 3>();
  const double orthonormality_error =
      (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double determinant = rotation.determinant();
  if (orthonormality_error > kRotationTolerance || determinant <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: pose's 3x3 block is not a rotation (|R^T R - I| = %.3g, det = %.6g)", where,
                        orthonormality_error, determinant));
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d nearest_rotation = svd.matrixU() * svd.matrixV().transpose();
  return Se3d(So3<double>::FromMatrix(nearest_rotation), world_from_camera.topRightCorner<3, 1>());
}

bool IsDirectory(const std::string& path) {
  std::error_code error;
  return fs::is_directory(path, error);
}

bool IsRegularFile(const std::string& path) {
  std::error_code error;
  return fs::is_regular_file(path, error);
}

std::string JoinPath(const std::string& folder, const std::string& name) {
  if (folder.empty()) return name;
  if (folder.back() == '/') return folder + name;
  return absl::StrCat(folder, "/", name);
}

std::string FileName(const std::string& path) {
  std::string trimmed = path;
  while (trimmed.size() > 1 && trimmed.back() == '/') trimmed.pop_back();
  const size_t slash = trimmed.rfind('/');
  return slash == std::string::npos ? trimmed : trimmed.substr(slash + 1);
}

std::string FileStem(const std::string& name) {
  const size_t dot = name.rfind('.');
  return (dot == std::string::npos || dot == 0) ? name : name.substr(0, dot);
}

std::string LowerExtension(const std::string& name) {
  const size_t dot = name.rfind('.');
  if (dot == std::string::npos || dot == 0) return "";
  return absl::AsciiStrToLower(name.substr(dot));
}

absl::StatusOr<std::vector<std::string>> ListFiles(const std::string& folder,
                                                   const std::vector<std::string>& extensions) {
  if (absl::Status status = RequireDirectory(folder, "folder"); !status.ok()) return status;
  std::vector<std::string> names;
  std::error_code error;
  for (fs::directory_iterator it(folder, error), end; !error && it != end; it.increment(error)) {
    std::error_code type_error;
    if (!it->is_regular_file(type_error)) continue;
    std::string name = it->path().filename().string();
    if (std::find(extensions.begin(), extensions.end(), LowerExtension(name)) != extensions.end()) {
      names.push_back(std::move(name));
    }
  }
  if (error) return absl::PermissionDeniedError(absl::StrCat(folder, ": cannot list: ", error.message()));
  std::sort(names.begin(), names.end());
  return names;
}

absl::Status RequireDirectory(const std::string& path, absl::string_view what) {
  std::error_code error;
  if (!fs::exists(path, error)) return absl::NotFoundError(absl::StrCat(path, ": ", what, " not found"));
  if (!fs::is_directory(path, error)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", what, " is not a folder"));
  }
  return absl::OkStatus();
}

absl::Status RequireFile(const std::string& path, absl::string_view what) {
  std::error_code error;
  if (!fs::exists(path, error)) return absl::NotFoundError(absl::StrCat(path, ": ", what, " not found"));
  if (fs::is_directory(path, error)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", what, " is a folder, expected a file"));
  }
  return absl::OkStatus();
}

std::optional<int64_t> ParseFrameNumber(absl::string_view text) {
  if (text.empty() || text.size() > 18) return std::nullopt;  // 18 digits always fit in int64
  int64_t value = 0;
  for (const char c : text) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
    value = value * 10 + (c - '0');
  }
  return value;
}

int64_t TimestampFromIndex(int64_t index, double fps) {
  return std::llround(static_cast<double>(index) * 1e9 / fps);
}

std::vector<int64_t> SelectFrames(int64_t count, const DatasetOptions& options) {
  std::vector<int64_t> selected;
  for (int64_t i = 0; i < count; i += options.stride) {
    if (options.max_frames >= 0 && static_cast<int64_t>(selected.size()) >= options.max_frames) break;
    selected.push_back(i);
  }
  return selected;
}

absl::StatusOr<std::optional<CalibrationLine>> ResolveCalibration(const DatasetOptions& options,
                                                                  const std::string& dataset_calib_path) {
  if (!options.calibration_path.empty()) {
    auto line = ReadCalibrationFile(options.calibration_path);
    if (!line.ok()) return line.status();
    return std::optional<CalibrationLine>(*line);
  }
  if (!dataset_calib_path.empty() && IsRegularFile(dataset_calib_path)) {
    auto line = ReadCalibrationFile(dataset_calib_path);
    if (!line.ok()) return line.status();
    return std::optional<CalibrationLine>(*line);
  }
  return std::optional<CalibrationLine>();
}

std::string DescribeCalibration(const CameraCalibration& calibration) {
  const PinholeIntrinsics& k = calibration.intrinsics;
  std::string text = absl::StrFormat("%dx%d fx=%g fy=%g cx=%g cy=%g", calibration.width, calibration.height,
                                     k.fx, k.fy, k.cx, k.cy);
  const RadialTangentialDistortion& d = calibration.distortion;
  if (!d.IsZero())
    absl::StrAppendFormat(&text, " k1=%g k2=%g p1=%g p2=%g k3=%g", d.k1, d.k2, d.p1, d.p2, d.k3);
  return text;
}

}  // namespace hislam
