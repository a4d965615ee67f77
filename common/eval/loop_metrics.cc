#include "common/eval/loop_metrics.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "absl/strings/str_format.h"

namespace hislam {
namespace {

// The reference pose nearest in time, if within max_dt.
const StampedPose* Nearest(const Trajectory& reference, int64_t timestamp_ns, double max_dt_s) {
  auto it = std::lower_bound(reference.begin(), reference.end(), timestamp_ns,
                             [](const StampedPose& p, int64_t t) { return p.timestamp_ns < t; });
  const StampedPose* best = nullptr;
  for (auto candidate : {it, it == reference.begin() ? it : it - 1}) {
    if (candidate == reference.end()) continue;
    if (best == nullptr ||
        std::llabs(candidate->timestamp_ns - timestamp_ns) < std::llabs(best->timestamp_ns - timestamp_ns)) {
      best = &*candidate;
    }
  }
  if (best == nullptr || std::llabs(best->timestamp_ns - timestamp_ns) * 1e-9 > max_dt_s) return nullptr;
  return best;
}

}  // namespace

absl::Status LoopMetricsOptions::Validate() const {
  if (!(max_distance_m > 0.0) || !(max_angle_deg > 0.0) || !(max_time_difference_s >= 0.0)) {
    return absl::InvalidArgumentError(
        "LoopMetricsOptions: max_distance_m and max_angle_deg must be > 0, max_time_difference_s >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<LoopMetrics> EvaluateLoops(const Trajectory& reference, const std::vector<LoopPair>& loops,
                                          const LoopMetricsOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!std::is_sorted(reference.begin(), reference.end(), [](const StampedPose& a, const StampedPose& b) {
        return a.timestamp_ns < b.timestamp_ns;
      })) {
    return absl::InvalidArgumentError("EvaluateLoops: reference timestamps must be sorted");
  }
  LoopMetrics metrics;
  for (const LoopPair& pair : loops) {
    LoopPairEvaluation e;
    e.pair = pair;
    const StampedPose* a = Nearest(reference, pair.query_timestamp_ns, options.max_time_difference_s);
    const StampedPose* b = Nearest(reference, pair.match_timestamp_ns, options.max_time_difference_s);
    if (a == nullptr || b == nullptr) {
      ++metrics.unassociated;
      metrics.pairs.push_back(e);
      continue;
    }
    e.associated = true;
    e.distance_m = (a->world_from_camera.translation() - b->world_from_camera.translation()).norm();
    const Eigen::Vector3d za = a->world_from_camera.rotation() * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d zb = b->world_from_camera.rotation() * Eigen::Vector3d::UnitZ();
    e.angle_deg = std::acos(std::clamp(za.dot(zb), -1.0, 1.0)) * 180.0 / M_PI;
    e.is_true = e.distance_m <= options.max_distance_m && e.angle_deg <= options.max_angle_deg;
    ++(e.is_true ? metrics.true_loops : metrics.false_loops);
    metrics.pairs.push_back(e);
  }
  return metrics;
}

absl::StatusOr<std::vector<LoopPair>> ReadLoopPairs(const std::string& path) {
  std::ifstream file(path);
  if (!file) return absl::NotFoundError(absl::StrFormat("%s: cannot open", path));
  std::vector<LoopPair> pairs;
  std::string line;
  int number = 0;
  while (std::getline(file, line)) {
    ++number;
    std::istringstream in(line);
    std::string kind;
    if (!(in >> kind) || kind != "loop") continue;
    int64_t query = 0, match = 0;
    double query_s = 0.0, match_s = 0.0;
    if (!(in >> query >> match >> query_s >> match_s)) {
      return absl::InvalidArgumentError(absl::StrFormat("%s:%d: malformed loop line", path, number));
    }
    pairs.push_back({static_cast<int64_t>(std::llround(query_s * 1e9)),
                     static_cast<int64_t>(std::llround(match_s * 1e9))});
  }
  return pairs;
}

}  // namespace hislam
