// Reconstruction metrics of the iMAP / NICE-SLAM protocol (used by HI-SLAM, Tab. I-III):
//   - sample N points uniformly by area on the reconstruction and on the ground truth (surface_sampling.h);
//   - accuracy   = mean over reconstruction samples of the distance to the nearest ground-truth sample;
//   - completion = mean over ground-truth samples of the distance to the nearest reconstruction sample;
//   - completion ratio = share of ground-truth samples whose distance is < threshold (strictly, as the
//     reference scripts' `distances < 0.05`);
//   - precision = share of reconstruction samples within (<) threshold of the ground truth, recall = the
//     completion ratio, F-score = 2 P R / (P + R) (0 when P + R = 0).
// Nearest neighbours are exact point-to-point (KD-tree), as scipy's cKDTree in those scripts.
// Culling (HI-SLAM removes reconstructed faces outside the keyframe frusta hull) is not done here.
// Optionally (ground_truth_mask) completion and recall are scored on the ground truth a sequence observed
// only (view_coverage.h), as evaluations with culled ground-truth meshes do.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/io/mesh.h"

namespace hislam {

struct MeshMetricsOptions {
  int64_t num_samples = 200000;  // points sampled on each mesh (the protocol's 200k); >= 1
  double threshold_m = 0.05;     // completion-ratio / precision / recall threshold in metres; > 0
  uint64_t seed = 0;             // sampling seed (the two meshes use different streams of it)
  // gt_from_estimate, applied to the estimated mesh before sampling (e.g. a registration result).
  Eigen::Matrix4d estimate_transform = Eigen::Matrix4d::Identity();
  // When set, completion, completion ratio and recall use only the ground-truth samples it marks (for
  // example ObservedPoints of the sequence, view_coverage.h); accuracy and precision still measure against
  // every ground-truth sample, so a correct surface next to an unobserved one is not penalised. Unset = the
  // whole ground truth (the iMAP / NICE-SLAM protocol). It returns one flag per sample.
  std::function<absl::StatusOr<std::vector<bool>>(const std::vector<Eigen::Vector3d>& ground_truth_samples)>
      ground_truth_mask;

  absl::Status Validate() const;
};

// Distances in cm, ratios in percent: the units the papers report.
struct MeshMetrics {
  double accuracy_cm = 0.0;
  double completion_cm = 0.0;
  double completion_ratio_pct = 0.0;
  double precision_pct = 0.0;
  double recall_pct = 0.0;  // equals completion_ratio_pct
  double fscore_pct = 0.0;
  int64_t estimate_samples = 0;
  int64_t ground_truth_samples = 0;
  int64_t ground_truth_scored_samples = 0;  // those completion / recall use (all unless masked)
};

// Metrics from already sampled points (both non-empty and finite). When completion_mask is given (one flag
// per ground-truth sample, at least one set) completion and recall use the flagged samples only.
absl::StatusOr<MeshMetrics> ComputePointSetMetrics(const std::vector<Eigen::Vector3d>& estimate_samples,
                                                   const std::vector<Eigen::Vector3d>& ground_truth_samples,
                                                   double threshold_m,
                                                   const std::vector<bool>* completion_mask = nullptr);

// Samples both meshes and computes the metrics. A mesh without faces is a point cloud: its points are used as
// they are (an evenly strided subset of num_samples points when it has more). Errors name "estimate" /
// "ground truth" (empty mesh, zero area, bad face index, non-finite vertices) or the invalid option.
absl::StatusOr<MeshMetrics> EvaluateMesh(const TriangleMesh& estimate, const TriangleMesh& ground_truth,
                                         const MeshMetricsOptions& options = {});

// Reads both PLY files (errors name the file) and evaluates them.
absl::StatusOr<MeshMetrics> EvaluateMeshFiles(const std::string& estimate_path,
                                              const std::string& ground_truth_path,
                                              const MeshMetricsOptions& options = {});

// A 4x4 matrix from a text file with 16 numbers, row-major, separated by whitespace or commas; '#' starts a
// comment. The last row must be 0 0 0 1 (within 1e-9) so that it is an affine transform.
absl::StatusOr<Eigen::Matrix4d> ReadTransformFile(const std::string& path);

}  // namespace hislam
