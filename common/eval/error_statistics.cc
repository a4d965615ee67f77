#include "common/eval/error_statistics.h"

#include <algorithm>
#include <cmath>

namespace hislam {

ErrorStatistics ComputeErrorStatistics(const std::vector<double>& errors) {
  ErrorStatistics stats;
  if (errors.empty()) return stats;
  const double n = static_cast<double>(errors.size());
  stats.count = static_cast<int64_t>(errors.size());
  double sum = 0.0;
  stats.min = errors.front();
  stats.max = errors.front();
  for (const double e : errors) {
    sum += e;
    stats.sse += e * e;
    stats.min = std::min(stats.min, e);
    stats.max = std::max(stats.max, e);
  }
  stats.mean = sum / n;
  stats.rmse = std::sqrt(stats.sse / n);
  // Two-pass variance: the one-pass formula sse/n - mean^2 cancels badly for near-constant errors.
  double squared_deviation = 0.0;
  for (const double e : errors) squared_deviation += (e - stats.mean) * (e - stats.mean);
  stats.std = std::sqrt(squared_deviation / n);

  std::vector<double> sorted = errors;
  const size_t half = sorted.size() / 2;
  std::nth_element(sorted.begin(), sorted.begin() + half, sorted.end());
  const double upper = sorted[half];
  if (sorted.size() % 2 == 1) {
    stats.median = upper;
  } else {
    const double lower = *std::max_element(sorted.begin(), sorted.begin() + half);
    stats.median = 0.5 * (lower + upper);
  }
  return stats;
}

}  // namespace hislam
