// Depth L1 error in centimetres between estimated (e.g. rendered) and ground-truth depth maps stored as
// 16-bit PNGs, the "Depth L1 [cm]" of HI-SLAM Tab. I / IV.
//
// Per pixel, depth = stored value / units_per_meter (0 = invalid). A pixel counts when the ground truth is
// valid (> 0) and, by default, the estimate too (require_valid_estimate): a renderer that leaves holes is
// then scored on what it rendered; turn it off to score holes as |0 - gt|. Per file: mean |est - gt| * 100
// over its counted pixels. Overall: the pixel-weighted mean over all counted pixels, and the mean of the
// per-file means over files with at least one counted pixel.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/io/image_codec.h"

namespace hislam {

struct DepthL1Options {
  double estimate_units_per_meter = 6553.5;      // Replica-style 16-bit PNGs; > 0
  double ground_truth_units_per_meter = 6553.5;  // TUM 5000, ScanNet / ICL-NUIM 1000; > 0
  bool require_valid_estimate = true;            // count only pixels with est > 0 (see above)

  absl::Status Validate() const;
};

struct DepthFileL1 {
  std::string name;          // file name (the same in both directories)
  int64_t valid_pixels = 0;  // pixels counted
  double l1_cm = 0.0;        // mean absolute error over them (0 when none)
};

struct DepthL1Result {
  std::vector<DepthFileL1> files;  // matched files, sorted by name
  int64_t valid_pixels = 0;        // over all files
  double pixel_mean_l1_cm = 0.0;   // pixel-weighted mean
  double frame_mean_l1_cm = 0.0;   // mean of per-file means over files with valid pixels
  int64_t frames_with_valid_pixels = 0;
  int64_t unmatched_estimate_files = 0;      // PNGs only in the estimate directory
  int64_t unmatched_ground_truth_files = 0;  // PNGs only in the ground-truth directory

  int64_t matched_files() const { return static_cast<int64_t>(files.size()); }
};

// One pair of decoded images. Errors when the sizes differ (the names are used in the message).
absl::StatusOr<DepthFileL1> ComputeDepthL1(const Gray16Image& estimate, const Gray16Image& ground_truth,
                                           const DepthL1Options& options, const std::string& name = "depth");

// Matches `*.png` files (extension case-insensitive, not recursive) by file name. Errors: a directory
// missing, no matching names, a PNG that cannot be read, sizes that differ, no valid pixel at all.
absl::StatusOr<DepthL1Result> EvaluateDepthDirectories(const std::string& estimate_dir,
                                                       const std::string& ground_truth_dir,
                                                       const DepthL1Options& options = {});

}  // namespace hislam
