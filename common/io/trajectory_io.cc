#include "common/io/trajectory_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <system_error>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "common/core/status_macros.h"
#include "common/io/image_codec.h"

namespace hislam {
namespace {

constexpr uint64_t kNanosecondsPerSecond = 1000000000;

bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

absl::string_view Trim(absl::string_view text) {
  while (!text.empty() && IsSpace(text.front())) text.remove_prefix(1);
  while (!text.empty() && IsSpace(text.back())) text.remove_suffix(1);
  return text;
}

// Parses a finite double, locale-independently; a leading '+' is allowed.
bool ParseDouble(absl::string_view text, double* value) {
  if (!text.empty() && text.front() == '+') {
    text.remove_prefix(1);
    if (text.empty() || text.front() == '-') return false;  // "+-1"
  }
  const auto result = std::from_chars(text.data(), text.data() + text.size(), *value);
  return result.ec == std::errc() && result.ptr == text.data() + text.size() && std::isfinite(*value);
}

absl::Status BadTimestamp(absl::string_view text, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("invalid timestamp '", text, "': ", why));
}

// A non-empty, non-comment ('#') line of a text file: its 1-based number and its fields, split at white
// space (and at commas where requested).
struct TextLine {
  int number = 0;
  std::vector<absl::string_view> fields;
};

std::vector<TextLine> SplitTextLines(absl::string_view content, bool commas) {
  const auto separator = [commas](char c) { return IsSpace(c) || (commas && c == ','); };
  std::vector<TextLine> lines;
  size_t line_start = 0;
  int line_number = 0;
  while (line_start < content.size()) {
    size_t line_end = content.find('\n', line_start);
    if (line_end == absl::string_view::npos) line_end = content.size();
    const absl::string_view line = Trim(content.substr(line_start, line_end - line_start));
    line_start = line_end + 1;
    ++line_number;
    if (line.empty() || line.front() == '#') continue;
    TextLine split;
    split.number = line_number;
    size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && separator(line[i])) ++i;
      const size_t start = i;
      while (i < line.size() && !separator(line[i])) ++i;
      if (i > start) split.fields.push_back(line.substr(start, i - start));
    }
    lines.push_back(std::move(split));
  }
  return lines;
}

}  // namespace

// The number is taken apart into its decimal digits and the position of the decimal point (moved by the
// exponent), then the digits left of the point give whole seconds and the next nine give nanoseconds, all in
// integers. Nothing goes through a double, so "1341847980.722988" is exactly 1341847980722988000 ns (a
// double would be off by up to about 100 ns at this magnitude).
absl::StatusOr<int64_t> ParseSecondsToNanoseconds(const std::string& input) {
  const absl::string_view text = Trim(input);
  size_t pos = 0;
  bool negative = false;
  if (pos < text.size() && (text[pos] == '+' || text[pos] == '-')) negative = text[pos++] == '-';

  std::string digits;  // mantissa digits without the point, leading zeros dropped
  int64_t point = 0;   // number of mantissa digits before the decimal point (after dropping zeros)
  bool any_digit = false;
  for (; pos < text.size() && IsDigit(text[pos]); ++pos) {
    any_digit = true;
    if (digits.empty() && text[pos] == '0') continue;
    digits.push_back(text[pos]);
    ++point;
  }
  if (pos < text.size() && text[pos] == '.') {
    ++pos;
    for (; pos < text.size() && IsDigit(text[pos]); ++pos) {
      any_digit = true;
      if (digits.empty() && text[pos] == '0') {
        --point;  // a leading fractional zero shifts the first significant digit right
        continue;
      }
      digits.push_back(text[pos]);
    }
  }
  if (!any_digit) return BadTimestamp(text, "expected a decimal number");
  if (pos < text.size() && (text[pos] == 'e' || text[pos] == 'E')) {
    ++pos;
    bool exponent_negative = false;
    if (pos < text.size() && (text[pos] == '+' || text[pos] == '-')) exponent_negative = text[pos++] == '-';
    if (pos == text.size() || !IsDigit(text[pos])) return BadTimestamp(text, "missing exponent digits");
    int64_t exponent = 0;
    for (; pos < text.size() && IsDigit(text[pos]); ++pos) {
      // Saturate: anything beyond a few thousand is either zero or out of range anyway.
      exponent = std::min<int64_t>(exponent * 10 + (text[pos] - '0'), 100000);
    }
    point += exponent_negative ? -exponent : exponent;
  }
  if (pos != text.size()) return BadTimestamp(text, "unexpected characters");
  if (digits.empty()) return int64_t{0};  // zero, whatever the exponent

  // Integer seconds: digits[0, point), padded with zeros when point runs past the digits.
  if (point > 19) return BadTimestamp(text, "out of the int64 nanosecond range");
  uint64_t seconds = 0;
  for (int64_t i = 0; i < point; ++i) {
    const int digit = i < static_cast<int64_t>(digits.size()) ? digits[i] - '0' : 0;
    if (seconds > (std::numeric_limits<uint64_t>::max() - digit) / 10) {
      return BadTimestamp(text, "out of the int64 nanosecond range");
    }
    seconds = seconds * 10 + digit;
  }
  // Nine fractional digits, then round half away from zero on the tenth.
  uint64_t nanos = 0;
  for (int64_t i = point; i < point + 10; ++i) {
    const int digit = (i >= 0 && i < static_cast<int64_t>(digits.size())) ? digits[i] - '0' : 0;
    if (i < point + 9) {
      nanos = nanos * 10 + digit;
    } else if (digit >= 5) {
      ++nanos;
    }
  }
  const uint64_t limit = negative ? uint64_t{1} << 63 : (uint64_t{1} << 63) - 1;
  if (seconds > limit / kNanosecondsPerSecond || seconds * kNanosecondsPerSecond > limit - nanos) {
    return BadTimestamp(text, "out of the int64 nanosecond range");
  }
  const uint64_t magnitude = seconds * kNanosecondsPerSecond + nanos;
  // Negating in unsigned arithmetic keeps INT64_MIN representable.
  return negative ? static_cast<int64_t>(~magnitude + 1) : static_cast<int64_t>(magnitude);
}

std::string FormatNanosecondsAsSeconds(int64_t timestamp_ns) {
  const bool negative = timestamp_ns < 0;
  const uint64_t magnitude =
      negative ? ~static_cast<uint64_t>(timestamp_ns) + 1 : static_cast<uint64_t>(timestamp_ns);
  return absl::StrFormat("%s%d.%09d", negative ? "-" : "", magnitude / kNanosecondsPerSecond,
                         magnitude % kNanosecondsPerSecond);
}

absl::StatusOr<Trajectory> ReadTumTrajectory(const std::string& path) {
  ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, ReadFileBytes(path));
  const absl::string_view content(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  Trajectory trajectory;
  trajectory.reserve(bytes.size() / 64);
  for (const TextLine& line : SplitTextLines(content, /*commas=*/true)) {
    const std::vector<absl::string_view>& fields = line.fields;
    const std::string where = absl::StrCat(path, ":", line.number, ": ");
    if (fields.size() != 8) {
      return absl::InvalidArgumentError(absl::StrCat(where, "expected 8 values, got ", fields.size()));
    }
    absl::StatusOr<int64_t> timestamp = ParseSecondsToNanoseconds(std::string(fields[0]));
    if (!timestamp.ok()) return absl::InvalidArgumentError(absl::StrCat(where, timestamp.status().message()));
    double values[7];
    for (int k = 0; k < 7; ++k) {
      if (!ParseDouble(fields[k + 1], &values[k])) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "value ", k + 2, " '", fields[k + 1], "' is not a finite number"));
      }
    }
    // TUM order: tx ty tz qx qy qz qw.
    Eigen::Quaterniond rotation(values[6], values[3], values[4], values[5]);
    const double norm = rotation.norm();
    if (!(norm > 1e-12) || !std::isfinite(norm)) {
      return absl::InvalidArgumentError(absl::StrCat(where, "quaternion has zero norm"));
    }
    rotation.coeffs() /= norm;
    StampedPose pose;
    pose.timestamp_ns = *timestamp;
    pose.world_from_camera = Se3d(rotation, Eigen::Vector3d(values[0], values[1], values[2]));
    trajectory.push_back(pose);
  }
  return trajectory;
}

absl::StatusOr<Trajectory> ReadRedwoodLogTrajectory(const std::string& path, double fps) {
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": fps must be positive, got ", fps));
  }
  ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, ReadFileBytes(path));
  const absl::string_view content(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  const std::vector<TextLine> lines = SplitTextLines(content, /*commas=*/false);
  if (lines.size() % 5 != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", lines.size(), " non-empty lines, expected blocks of 5 (header + 4x4 matrix)"));
  }
  Trajectory trajectory;
  for (size_t block = 0; block < lines.size(); block += 5) {
    const std::string where = absl::StrCat(path, ":", lines[block].number, ": ");
    double index = 0.0;
    if (lines[block].fields.empty() || !ParseDouble(lines[block].fields[0], &index) || index < 0.0 ||
        index != std::floor(index)) {
      return absl::InvalidArgumentError(absl::StrCat(where, "expected a header starting with the frame index"));
    }
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r) {
      const int number = lines[block + 1 + r].number;
      const std::vector<absl::string_view>& fields = lines[block + 1 + r].fields;
      if (fields.size() != 4) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ":", number, ": expected 4 matrix values, got ", fields.size()));
      }
      for (int c = 0; c < 4; ++c) {
        if (!ParseDouble(fields[c], &m(r, c))) {
          return absl::InvalidArgumentError(absl::StrCat(path, ":", number, ": '", fields[c],
                                                         "' is not a finite number"));
        }
      }
    }
    const Eigen::Matrix3d rotation = m.topLeftCorner<3, 3>();
    if (std::abs(rotation.determinant() - 1.0) > 1e-2) {
      return absl::InvalidArgumentError(absl::StrCat(where, "the matrix is not a rotation (determinant ",
                                                     rotation.determinant(), ")"));
    }
    Eigen::Quaterniond q(rotation);
    q.normalize();
    StampedPose pose;
    pose.timestamp_ns = static_cast<int64_t>(std::llround(index / fps * 1e9));
    pose.world_from_camera = Se3d(q, m.topRightCorner<3, 1>());
    trajectory.push_back(pose);
  }
  return trajectory;
}

absl::Status WriteTumTrajectory(const std::string& path, const Trajectory& trajectory) {
  std::string text = "# timestamp tx ty tz qx qy qz qw\n";
  text.reserve(text.size() + trajectory.size() * 160);
  char buffer[64];
  // Shortest decimal that reads back to the same double: exact round trips without 17-digit noise.
  const auto append_double = [&](double value) {
    const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
    text.push_back(' ');
    text.append(buffer, result.ptr);
  };
  for (size_t i = 0; i < trajectory.size(); ++i) {
    const Se3d& pose = trajectory[i].world_from_camera;
    const Eigen::Vector3d& t = pose.translation();
    const Eigen::Quaterniond& q = pose.rotation().quaternion();
    const double values[7] = {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
    for (double v : values) {
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": pose ", i, " has a non-finite value; not writing it"));
      }
    }
    text += FormatNanosecondsAsSeconds(trajectory[i].timestamp_ns);
    for (double v : values) append_double(v);
    text.push_back('\n');
  }
  return WriteFileBytes(path, std::vector<uint8_t>(text.begin(), text.end()));
}

}  // namespace hislam
