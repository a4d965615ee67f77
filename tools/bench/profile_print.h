// The benchmarks' printout of an operator profile (common/pipeline/operator_profile.h) as `key value` lines:
//   <count_key> <n>  what was profiled (frames, iterations)
//   profile_window_ms, profile_device_busy_ms, profile_device_busy_pct, profile_device_events,
//   profile_host_events
//   profile_scope <ms> <calls> <launches> <waits> <wait_ms> <name>
//   profile_device_scope <ms> <count> <name>, profile_device <ms> <count> <name>,
//   profile_host_self <ms> <count> <name> (the top `top` lines of the last two)
// Header-only: each benchmark that profiles is one translation unit.
#pragma once

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "common/pipeline/operator_profile.h"

namespace hislam {

// Long kernel names (templates) are cut so that a line stays readable.
inline std::string ShortenedProfileName(const std::string& name) {
  constexpr size_t kMaxLength = 160;
  return name.size() <= kMaxLength ? name : name.substr(0, kMaxLength) + "...";
}

inline void PrintProfile(const std::vector<ProfiledEvent>& events, const char* count_key, int count,
                         int top) {
  const ProfileSummary summary = SummarizeProfile(events);
  std::printf("%s %d\nprofile_window_ms %.1f\nprofile_device_busy_ms %.1f\n", count_key, count,
              summary.window_ms, summary.device_busy_ms);
  std::printf("profile_device_busy_pct %.1f\nprofile_device_events %lld\nprofile_host_events %lld\n",
              summary.window_ms > 0 ? 100.0 * summary.device_busy_ms / summary.window_ms : 0.0,
              static_cast<long long>(summary.device_events), static_cast<long long>(summary.host_events));
  auto table = [&](const char* key, const std::vector<ProfileTotal>& totals, size_t lines) {
    for (size_t k = 0; k < std::min(lines, totals.size()); ++k) {
      std::printf("%s %.2f %lld %s\n", key, totals[k].milliseconds, static_cast<long long>(totals[k].count),
                  ShortenedProfileName(totals[k].name).c_str());
    }
  };
  for (const ProfileTotal& scope : summary.scopes) {
    std::printf("profile_scope %.2f %lld %lld %lld %.2f %s\n", scope.milliseconds,
                static_cast<long long>(scope.count), static_cast<long long>(scope.launches),
                static_cast<long long>(scope.waits), scope.wait_ms, scope.name.c_str());
  }
  table("profile_device_scope", summary.device_scopes, summary.device_scopes.size());
  table("profile_device", summary.device, static_cast<size_t>(top));
  table("profile_host_self", summary.host, static_cast<size_t>(top));
}

}  // namespace hislam
