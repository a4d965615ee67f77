#include "common/eval/depth_metrics.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"

namespace hislam {

absl::Status DepthL1Options::Validate() const {
  if (!(estimate_units_per_meter > 0.0) || !std::isfinite(estimate_units_per_meter)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DepthL1Options.estimate_units_per_meter must be finite and > 0, got %g", estimate_units_per_meter));
  }
  if (!(ground_truth_units_per_meter > 0.0) || !std::isfinite(ground_truth_units_per_meter)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("DepthL1Options.ground_truth_units_per_meter must be finite and > 0, got %g",
                        ground_truth_units_per_meter));
  }
  return absl::OkStatus();
}

absl::StatusOr<DepthFileL1> ComputeDepthL1(const Gray16Image& estimate, const Gray16Image& ground_truth,
                                           const DepthL1Options& options, const std::string& name) {
  RETURN_IF_ERROR(options.Validate());
  if (estimate.width != ground_truth.width || estimate.height != ground_truth.height) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: estimate is %dx%d but ground truth is %dx%d", name,
                                                      estimate.width, estimate.height, ground_truth.width,
                                                      ground_truth.height));
  }
  const size_t count = static_cast<size_t>(estimate.width) * estimate.height;
  if (estimate.pixels.size() != count || ground_truth.pixels.size() != count) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": pixel buffer size does not match width x height"));
  }
  // Raw 16-bit values are divided in double: no float rounding of the decoded depth enters the metric.
  const double est_scale = 1.0 / options.estimate_units_per_meter;
  const double gt_scale = 1.0 / options.ground_truth_units_per_meter;
  DepthFileL1 result;
  result.name = name;
  double sum_m = 0.0;
  for (size_t i = 0; i < count; ++i) {
    const uint16_t gt = ground_truth.pixels[i];
    const uint16_t est = estimate.pixels[i];
    if (gt == 0 || (options.require_valid_estimate && est == 0)) continue;
    sum_m += std::abs(est * est_scale - gt * gt_scale);
    ++result.valid_pixels;
  }
  if (result.valid_pixels > 0) result.l1_cm = 100.0 * sum_m / static_cast<double>(result.valid_pixels);
  return result;
}

namespace {

bool HasPngExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".png";
}

absl::StatusOr<std::map<std::string, std::filesystem::path>> ListPngs(const std::string& dir,
                                                                      const char* role) {
  std::error_code error;
  if (!std::filesystem::is_directory(dir, error)) {
    return absl::NotFoundError(absl::StrCat(dir, ": ", role, " depth directory does not exist"));
  }
  std::map<std::string, std::filesystem::path> files;
  std::filesystem::directory_iterator it(dir, error);
  if (error) return absl::UnavailableError(absl::StrCat(dir, ": cannot list directory: ", error.message()));
  for (const auto& entry : it) {
    if (!entry.is_regular_file(error) || !HasPngExtension(entry.path())) continue;
    files.emplace(entry.path().filename().string(), entry.path());
  }
  return files;
}

}  // namespace

absl::StatusOr<DepthL1Result> EvaluateDepthDirectories(const std::string& estimate_dir,
                                                       const std::string& ground_truth_dir,
                                                       const DepthL1Options& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const auto estimate_files, ListPngs(estimate_dir, "estimated"));
  ASSIGN_OR_RETURN(const auto ground_truth_files, ListPngs(ground_truth_dir, "ground-truth"));

  DepthL1Result result;
  for (const auto& [name, path] : ground_truth_files) {
    if (estimate_files.count(name) == 0) ++result.unmatched_ground_truth_files;
  }
  double sum_cm_weighted = 0.0;
  double sum_frame_cm = 0.0;
  for (const auto& [name, estimate_path] : estimate_files) {
    const auto gt = ground_truth_files.find(name);
    if (gt == ground_truth_files.end()) {
      ++result.unmatched_estimate_files;
      continue;
    }
    ASSIGN_OR_RETURN(const Gray16Image estimate, ReadGray16Png(estimate_path.string()));
    ASSIGN_OR_RETURN(const Gray16Image ground_truth, ReadGray16Png(gt->second.string()));
    absl::StatusOr<DepthFileL1> file = ComputeDepthL1(estimate, ground_truth, options, name);
    if (!file.ok()) {
      return absl::Status(
          file.status().code(),
          absl::StrCat(estimate_path.string(), " vs ", gt->second.string(), ": ", file.status().message()));
    }
    result.valid_pixels += file->valid_pixels;
    sum_cm_weighted += file->l1_cm * static_cast<double>(file->valid_pixels);
    if (file->valid_pixels > 0) {
      sum_frame_cm += file->l1_cm;
      ++result.frames_with_valid_pixels;
    }
    result.files.push_back(*std::move(file));
  }
  if (result.files.empty()) {
    return absl::NotFoundError(
        absl::StrFormat("no PNG file names match between %s (%d PNGs) and %s (%d PNGs)", estimate_dir,
                        estimate_files.size(), ground_truth_dir, ground_truth_files.size()));
  }
  if (result.valid_pixels == 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("no pixel is valid in both %s and %s over %d matched files", estimate_dir,
                        ground_truth_dir, result.files.size()));
  }
  result.pixel_mean_l1_cm = sum_cm_weighted / static_cast<double>(result.valid_pixels);
  result.frame_mean_l1_cm = sum_frame_cm / static_cast<double>(result.frames_with_valid_pixels);
  return result;
}

}  // namespace hislam
