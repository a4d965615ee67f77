// Summary statistics of a list of per-sample errors, with the definitions evo reports (numpy semantics).
#pragma once

#include <cstdint>
#include <vector>

namespace hislam {

// All fields are in the unit of the errors. A default-constructed value (count 0) means "no errors".
struct ErrorStatistics {
  int64_t count = 0;
  double rmse = 0.0;  // sqrt(sse / count)
  double mean = 0.0;
  double median = 0.0;  // mean of the two middle values when count is even (numpy.median)
  double std = 0.0;     // population standard deviation, ddof = 0 (numpy.std)
  double min = 0.0;
  double max = 0.0;
  double sse = 0.0;  // sum of squared errors
};

ErrorStatistics ComputeErrorStatistics(const std::vector<double>& errors);

}  // namespace hislam
