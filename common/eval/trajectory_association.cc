#include "common/eval/trajectory_association.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "absl/strings/str_format.h"

namespace hislam {

absl::Status AssociationOptions::Validate() const {
  if (!(max_time_difference_s >= 0.0) || !std::isfinite(max_time_difference_s)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "AssociationOptions.max_time_difference_s must be finite and >= 0, got %g", max_time_difference_s));
  }
  if (!std::isfinite(time_offset_s)) {
    return absl::InvalidArgumentError("AssociationOptions.time_offset_s must be finite");
  }
  return absl::OkStatus();
}

double NanosecondsToSeconds(int64_t timestamp_ns) {
  // A plain `timestamp_ns * 1e-9` rounds twice (int64 -> double already loses digits for stamps around 1e18
  // ns), so it can differ in the last bit from the float evo parses from the file. strtod rounds the exact
  // decimal once, which is what Python's float() does.
  const bool negative = timestamp_ns < 0;
  // Work on the unsigned magnitude so INT64_MIN does not overflow.
  const uint64_t magnitude =
      negative ? static_cast<uint64_t>(-(timestamp_ns + 1)) + 1u : static_cast<uint64_t>(timestamp_ns);
  const std::string text =
      absl::StrFormat("%s%d.%09d", negative ? "-" : "", magnitude / 1000000000u, magnitude % 1000000000u);
  return std::strtod(text.c_str(), nullptr);
}

namespace {

bool IsSortedNonDecreasing(const std::vector<double>& values) {
  return std::is_sorted(values.begin(), values.end());
}

// numpy.argmin(|searched - stamp|) for sorted `searched`. For j below the insertion point p, searched[j] <
// stamp and fl(searched[j] - stamp) is non-decreasing in j (rounding is monotone), so |diff| is
// non-increasing; from p on it is non-decreasing. The first global minimum is therefore either the first
// index of the left-hand run of values equal to searched[p - 1] in difference, or p itself.
int64_t SortedArgMin(const std::vector<double>& searched, double stamp, double* best_diff) {
  const int64_t n = static_cast<int64_t>(searched.size());
  const int64_t p = std::lower_bound(searched.begin(), searched.end(), stamp) - searched.begin();
  int64_t best = -1;
  double best_value = 0.0;
  if (p > 0) {
    int64_t j = p - 1;
    const double d = std::abs(searched[j] - stamp);
    while (j > 0 && std::abs(searched[j - 1] - stamp) == d) --j;
    best = j;
    best_value = d;
  }
  if (p < n) {
    const double d = std::abs(searched[p] - stamp);
    if (best < 0 || d < best_value) {
      best = p;
      best_value = d;
    }
  }
  *best_diff = best_value;
  return best;
}

int64_t ExhaustiveArgMin(const std::vector<double>& searched, double stamp, double* best_diff) {
  int64_t best = 0;
  double best_value = std::abs(searched[0] - stamp);
  for (size_t j = 1; j < searched.size(); ++j) {
    const double d = std::abs(searched[j] - stamp);
    if (d < best_value) {
      best_value = d;
      best = static_cast<int64_t>(j);
    }
  }
  *best_diff = best_value;
  return best;
}

}  // namespace

void MatchTimeIndices(const std::vector<double>& iterated, const std::vector<double>& searched,
                      double max_diff, std::vector<int64_t>* iterated_indices,
                      std::vector<int64_t>* searched_indices) {
  iterated_indices->clear();
  searched_indices->clear();
  if (searched.empty()) return;
  const bool sorted = IsSortedNonDecreasing(searched);
  for (size_t i = 0; i < iterated.size(); ++i) {
    double diff = 0.0;
    const int64_t j =
        sorted ? SortedArgMin(searched, iterated[i], &diff) : ExhaustiveArgMin(searched, iterated[i], &diff);
    if (diff <= max_diff) {
      iterated_indices->push_back(static_cast<int64_t>(i));
      searched_indices->push_back(j);
    }
  }
}

absl::StatusOr<TimeAssociation> AssociateTrajectories(const Trajectory& reference, const Trajectory& estimate,
                                                      const AssociationOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (reference.empty()) return absl::InvalidArgumentError("reference trajectory has no poses");
  if (estimate.empty()) return absl::InvalidArgumentError("estimated trajectory has no poses");

  std::vector<double> reference_s(reference.size()), estimate_s(estimate.size());
  for (size_t i = 0; i < reference.size(); ++i)
    reference_s[i] = NanosecondsToSeconds(reference[i].timestamp_ns);
  for (size_t i = 0; i < estimate.size(); ++i) estimate_s[i] = NanosecondsToSeconds(estimate[i].timestamp_ns);

  TimeAssociation association;
  // evo: snd_longer = len(traj_2) > len(traj_1); the longer one's stamps get +offset (or -offset when the
  // reference is the longer one).
  const bool estimate_longer = estimate.size() > reference.size();
  association.estimate_iterated = !estimate_longer;
  if (estimate_longer) {
    for (double& t : estimate_s) t += options.time_offset_s;
    MatchTimeIndices(reference_s, estimate_s, options.max_time_difference_s, &association.reference_indices,
                     &association.estimate_indices);
  } else {
    for (double& t : reference_s) t += -options.time_offset_s;
    MatchTimeIndices(estimate_s, reference_s, options.max_time_difference_s, &association.estimate_indices,
                     &association.reference_indices);
  }
  if (association.size() == 0) {
    return absl::NotFoundError(absl::StrFormat(
        "found no matching timestamps between the reference (%d poses) and the estimate (%d poses) with max. "
        "time difference %g s and time offset %g s",
        reference.size(), estimate.size(), options.max_time_difference_s, options.time_offset_s));
  }
  return association;
}

}  // namespace hislam
