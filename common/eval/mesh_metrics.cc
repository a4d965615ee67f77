#include "common/eval/mesh_metrics.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "common/core/status_macros.h"
#include "common/eval/point_kdtree.h"
#include "common/eval/surface_sampling.h"
#include "common/io/ply_io.h"

namespace hislam {

absl::Status MeshMetricsOptions::Validate() const {
  if (num_samples < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("MeshMetricsOptions.num_samples must be >= 1, got %d", num_samples));
  }
  if (!(threshold_m > 0.0) || !std::isfinite(threshold_m)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("MeshMetricsOptions.threshold_m must be finite and > 0, got %g", threshold_m));
  }
  if (!estimate_transform.allFinite()) {
    return absl::InvalidArgumentError("MeshMetricsOptions.estimate_transform is not finite");
  }
  return absl::OkStatus();
}

namespace {

absl::Status CheckSamples(const std::vector<Eigen::Vector3d>& samples, const char* name) {
  if (samples.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": no sample points"));
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!samples[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrFormat("%s: sample point %d is not finite", name, i));
    }
  }
  return absl::OkStatus();
}

struct DistanceSummary {
  double mean = 0.0;
  double fraction_below = 0.0;
};

DistanceSummary Summarise(const std::vector<double>& distances, double threshold) {
  // Sums in double over <= a few million values: the rounding error is far below the reported precision.
  double sum = 0.0;
  int64_t below = 0;
  for (const double d : distances) {
    sum += d;
    if (d < threshold) ++below;
  }
  const double n = static_cast<double>(distances.size());
  return {sum / n, static_cast<double>(below) / n};
}

}  // namespace

absl::StatusOr<MeshMetrics> ComputePointSetMetrics(const std::vector<Eigen::Vector3d>& estimate_samples,
                                                   const std::vector<Eigen::Vector3d>& ground_truth_samples,
                                                   double threshold_m,
                                                   const std::vector<bool>* completion_mask) {
  if (!(threshold_m > 0.0) || !std::isfinite(threshold_m)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("threshold must be finite and > 0, got %g", threshold_m));
  }
  RETURN_IF_ERROR(CheckSamples(estimate_samples, "estimate"));
  RETURN_IF_ERROR(CheckSamples(ground_truth_samples, "ground truth"));

  std::vector<Eigen::Vector3d> scored;
  if (completion_mask != nullptr) {
    if (completion_mask->size() != ground_truth_samples.size()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("completion mask has %d flags for %d ground-truth samples", completion_mask->size(),
                          ground_truth_samples.size()));
    }
    for (size_t k = 0; k < ground_truth_samples.size(); ++k) {
      if ((*completion_mask)[k]) scored.push_back(ground_truth_samples[k]);
    }
    if (scored.empty()) {
      return absl::InvalidArgumentError("completion mask keeps no ground-truth sample (nothing observed)");
    }
  }
  const std::vector<Eigen::Vector3d>& completion_samples =
      completion_mask != nullptr ? scored : ground_truth_samples;

  const PointKdTree ground_truth_tree(ground_truth_samples);
  const PointKdTree estimate_tree(estimate_samples);
  const DistanceSummary to_gt = Summarise(ground_truth_tree.NearestDistances(estimate_samples), threshold_m);
  const DistanceSummary to_est = Summarise(estimate_tree.NearestDistances(completion_samples), threshold_m);

  MeshMetrics metrics;
  metrics.estimate_samples = static_cast<int64_t>(estimate_samples.size());
  metrics.ground_truth_samples = static_cast<int64_t>(ground_truth_samples.size());
  metrics.ground_truth_scored_samples = static_cast<int64_t>(completion_samples.size());
  metrics.accuracy_cm = 100.0 * to_gt.mean;
  metrics.completion_cm = 100.0 * to_est.mean;
  metrics.completion_ratio_pct = 100.0 * to_est.fraction_below;
  const double precision = to_gt.fraction_below;
  const double recall = to_est.fraction_below;
  metrics.precision_pct = 100.0 * precision;
  metrics.recall_pct = 100.0 * recall;
  metrics.fscore_pct =
      precision + recall > 0.0 ? 100.0 * 2.0 * precision * recall / (precision + recall) : 0.0;
  return metrics;
}

namespace {

// A point cloud (no faces) is scored by its own points, transformed; beyond num_samples points an evenly
// strided subset is kept, so the cost stays that of the protocol's sample count.
absl::StatusOr<std::vector<Eigen::Vector3d>> CloudPoints(const TriangleMesh& cloud, const Eigen::Matrix4d& transform,
                                                        int64_t max_points, const std::string& name) {
  if (cloud.vertices.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": no vertices"));
  const int64_t count = static_cast<int64_t>(cloud.vertices.size());
  const int64_t kept = std::min(count, max_points);
  std::vector<Eigen::Vector3d> points;
  points.reserve(kept);
  for (int64_t k = 0; k < kept; ++k) {
    const Eigen::Vector3d v = cloud.vertices[(k * count) / kept].cast<double>();
    if (!v.allFinite()) return absl::InvalidArgumentError(absl::StrCat(name, ": a vertex is not finite"));
    points.push_back(transform.topLeftCorner<3, 3>() * v + transform.topRightCorner<3, 1>());
  }
  return points;
}

}  // namespace

absl::StatusOr<MeshMetrics> EvaluateMesh(const TriangleMesh& estimate, const TriangleMesh& ground_truth,
                                         const MeshMetricsOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  // Meshes are sampled by area; point clouds (no faces) are scored by their own points.
  auto points_of = [&options](const TriangleMesh& mesh, const Eigen::Matrix4d& transform, uint64_t stream,
                              const std::string& name) -> absl::StatusOr<std::vector<Eigen::Vector3d>> {
    if (mesh.faces.empty()) return CloudPoints(mesh, transform, options.num_samples, name);
    SurfaceSamplingOptions sampling;
    sampling.num_samples = options.num_samples;
    sampling.seed = options.seed;
    sampling.stream = stream;
    sampling.transform = transform;
    return SampleSurface(mesh, sampling, name);
  };
  ASSIGN_OR_RETURN(const std::vector<Eigen::Vector3d> estimate_samples,
                   points_of(estimate, options.estimate_transform, 0, "estimate"));
  ASSIGN_OR_RETURN(const std::vector<Eigen::Vector3d> ground_truth_samples,
                   points_of(ground_truth, Eigen::Matrix4d::Identity(), 1, "ground truth"));
  if (!options.ground_truth_mask) {
    return ComputePointSetMetrics(estimate_samples, ground_truth_samples, options.threshold_m);
  }
  ASSIGN_OR_RETURN(const std::vector<bool> mask, options.ground_truth_mask(ground_truth_samples));
  return ComputePointSetMetrics(estimate_samples, ground_truth_samples, options.threshold_m, &mask);
}

absl::StatusOr<MeshMetrics> EvaluateMeshFiles(const std::string& estimate_path,
                                              const std::string& ground_truth_path,
                                              const MeshMetricsOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const TriangleMesh estimate, ReadPly(estimate_path));
  ASSIGN_OR_RETURN(const TriangleMesh ground_truth, ReadPly(ground_truth_path));
  absl::StatusOr<MeshMetrics> metrics = EvaluateMesh(estimate, ground_truth, options);
  if (!metrics.ok()) {
    return absl::Status(metrics.status().code(),
                        absl::StrCat("evaluating ", estimate_path, " against ", ground_truth_path, ": ",
                                     metrics.status().message()));
  }
  return metrics;
}

absl::StatusOr<Eigen::Matrix4d> ReadTransformFile(const std::string& path) {
  std::ifstream file(path);
  if (!file) return absl::NotFoundError(absl::StrCat(path, ": cannot open transform file"));
  std::vector<double> values;
  std::string line;
  int line_number = 0;
  while (std::getline(file, line)) {
    ++line_number;
    const size_t comment = line.find('#');
    if (comment != std::string::npos) line.resize(comment);
    for (absl::string_view token : absl::StrSplit(line, absl::ByAnyChar(" \t\r,"), absl::SkipEmpty())) {
      double value = 0.0;
      if (!absl::SimpleAtod(token, &value) || !std::isfinite(value)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ":", line_number, ": '", token, "' is not a finite number"));
      }
      values.push_back(value);
    }
  }
  if (values.size() != 16) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": expected 16 numbers (a row-major 4x4 matrix), found ", values.size()));
  }
  Eigen::Matrix4d transform;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) transform(r, c) = values[4 * r + c];
  }
  if ((transform.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": the last row must be 0 0 0 1"));
  }
  return transform;
}

}  // namespace hislam
