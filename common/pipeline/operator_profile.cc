#include "common/pipeline/operator_profile.h"

#ifndef HISLAM_NO_OPERATOR_PROFILE
#include <torch/csrc/autograd/profiler_kineto.h>
#endif

#include <algorithm>
#include <atomic>
#include <limits>
#include <map>
#include <set>
#include <thread>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace hislam {
namespace {

#ifndef HISLAM_NO_OPERATOR_PROFILE
namespace autograd_profiler = torch::autograd::profiler;
namespace profiler_impl = torch::profiler::impl;

// libtorch 1.13 reports microseconds (startUs, durationUs), 2.x nanoseconds (startNs, durationNs); the
// overload for the newer names wins where they exist. Returns {start, duration} in nanoseconds.
template <typename Event>
auto StartAndDurationNs(const Event& event, int)
    -> decltype(std::pair<int64_t, int64_t>(event.startNs(), event.durationNs())) {
  return {static_cast<int64_t>(event.startNs()), static_cast<int64_t>(event.durationNs())};
}
template <typename Event>
std::pair<int64_t, int64_t> StartAndDurationNs(const Event& event, long) {
  return {static_cast<int64_t>(event.startUs()) * 1000, static_cast<int64_t>(event.durationUs()) * 1000};
}

std::atomic<bool> profile_running{false};
std::thread::id profile_thread;
#endif

std::vector<ProfileTotal> Sorted(const std::map<std::string, ProfileTotal>& totals) {
  std::vector<ProfileTotal> sorted;
  sorted.reserve(totals.size());
  for (const auto& [name, total] : totals) sorted.push_back(total);
  std::sort(sorted.begin(), sorted.end(), [](const ProfileTotal& a, const ProfileTotal& b) {
    return a.milliseconds != b.milliseconds ? a.milliseconds > b.milliseconds : a.name < b.name;
  });
  return sorted;
}

void Add(std::map<std::string, ProfileTotal>* totals, const std::string& name, int64_t duration_us) {
  ProfileTotal& total = (*totals)[name];
  total.name = name;
  total.milliseconds += duration_us * 1e-3;
  ++total.count;
}

// The CUDA runtime and driver calls as the profiler names them.
bool IsLaunch(const std::string& name) {
  return absl::StartsWith(name, "cudaLaunchKernel") || absl::StartsWith(name, "cuLaunchKernel") ||
         absl::StartsWith(name, "cudaLaunchCooperativeKernel") || absl::StartsWith(name, "cudaGraphLaunch");
}
bool IsWait(const std::string& name) {
  return absl::StartsWith(name, "cudaStreamSynchronize") || absl::StartsWith(name, "cudaDeviceSynchronize") ||
         absl::StartsWith(name, "cudaEventSynchronize") || name == "cudaMemcpy" || name == "cudaMemcpy2D";
}

// An event's end; a negative duration counts as zero.
int64_t EndUs(const ProfiledEvent& event) { return event.start_us + std::max<int64_t>(event.duration_us, 0); }

std::string JsonEscaped(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      absl::StrAppendFormat(&out, "\\u%04x", static_cast<int>(c));
    } else {
      out += c;
    }
  }
  return out;
}

}  // namespace

#ifdef HISLAM_NO_OPERATOR_PROFILE
// Built without the profiler (CMake HISLAM_OPERATOR_PROFILE=OFF, for a libtorch whose profiler API differs).
absl::Status StartOperatorProfile(bool) {
  return absl::UnavailableError("StartOperatorProfile: built with HISLAM_OPERATOR_PROFILE=OFF");
}
absl::StatusOr<std::vector<ProfiledEvent>> StopOperatorProfile() {
  return absl::FailedPreconditionError("StopOperatorProfile: no profile was started on this thread");
}
#else
absl::Status StartOperatorProfile(bool with_cuda) {
  if (profile_running.exchange(true)) {
    return absl::FailedPreconditionError("StartOperatorProfile: a profile is already running");
  }
  try {
    const profiler_impl::ProfilerConfig config(profiler_impl::ProfilerState::KINETO,
                                               /*report_input_shapes=*/false, /*profile_memory=*/false);
    std::set<profiler_impl::ActivityType> activities = {profiler_impl::ActivityType::CPU};
    if (with_cuda) activities.insert(profiler_impl::ActivityType::CUDA);
    autograd_profiler::prepareProfiler(config, activities);
    autograd_profiler::enableProfiler(config, activities);
  } catch (const c10::Error& e) {
    profile_running.store(false);
    return absl::UnavailableError(absl::StrCat("StartOperatorProfile: ", e.what_without_backtrace()));
  }
  profile_thread = std::this_thread::get_id();
  return absl::OkStatus();
}

absl::StatusOr<std::vector<ProfiledEvent>> StopOperatorProfile() {
  if (!profile_running.load() || profile_thread != std::this_thread::get_id()) {
    return absl::FailedPreconditionError("StopOperatorProfile: no profile was started on this thread");
  }
  std::unique_ptr<autograd_profiler::ProfilerResult> result;
  try {
    result = autograd_profiler::disableProfiler();
  } catch (const c10::Error& e) {
    profile_running.store(false);
    return absl::InternalError(absl::StrCat("StopOperatorProfile: ", e.what_without_backtrace()));
  }
  profile_running.store(false);
  std::vector<ProfiledEvent> events;
  if (result == nullptr) return events;
  events.reserve(result->events().size());
  std::vector<int64_t> starts_ns;
  starts_ns.reserve(result->events().size());
  for (const autograd_profiler::KinetoEvent& kineto : result->events()) {
    ProfiledEvent event;
    event.name = kineto.name();
    event.on_device = kineto.deviceType() != c10::DeviceType::CPU;
    const auto [start_ns, duration_ns] = StartAndDurationNs(kineto, 0);
    starts_ns.push_back(start_ns);
    event.duration_us = duration_ns / 1000;
    event.thread = event.on_device ? 0 : kineto.startThreadId();
    events.push_back(std::move(event));
  }
  if (events.empty()) return events;
  const int64_t first_ns = *std::min_element(starts_ns.begin(), starts_ns.end());
  for (size_t k = 0; k < events.size(); ++k) events[k].start_us = (starts_ns[k] - first_ns) / 1000;
  return events;
}
#endif

ProfileSummary SummarizeProfile(const std::vector<ProfiledEvent>& events) {
  ProfileSummary summary;
  if (events.empty()) return summary;
  int64_t first = std::numeric_limits<int64_t>::max(), last = std::numeric_limits<int64_t>::min();
  std::vector<std::pair<int64_t, int64_t>> device_intervals;
  std::map<uint64_t, std::vector<const ProfiledEvent*>> host_by_thread;
  std::map<std::string, ProfileTotal> device, host, scopes, device_scopes;
  for (const ProfiledEvent& event : events) {
    const int64_t duration = EndUs(event) - event.start_us;
    first = std::min(first, event.start_us);
    last = std::max(last, EndUs(event));
    if (event.on_device && absl::StartsWith(event.name, kProfileScopePrefix)) {
      // Kineto's device-side span of a marked scope (first to last kernel, gaps included): not device work.
      Add(&device_scopes, event.name, duration);
    } else if (event.on_device) {
      ++summary.device_events;
      device_intervals.emplace_back(event.start_us, EndUs(event));
      Add(&device, event.name, duration);
    } else {
      ++summary.host_events;
      host_by_thread[event.thread].push_back(&event);
    }
  }
  summary.window_ms = (last - first) * 1e-3;

  std::sort(device_intervals.begin(), device_intervals.end());
  int64_t busy = 0, open_begin = 0, open_end = std::numeric_limits<int64_t>::min();
  for (const auto& [begin, end] : device_intervals) {
    if (begin > open_end) {
      if (open_end > open_begin) busy += open_end - open_begin;
      open_begin = begin;
      open_end = end;
    } else {
      open_end = std::max(open_end, end);
    }
  }
  if (open_end > open_begin) busy += open_end - open_begin;
  summary.device_busy_ms = busy * 1e-3;

  // Self time per thread: events sorted by start (the enclosing one first when two start together) nest as a
  // stack; each event's time is taken off its innermost enclosing event. An event that outlasts its parent
  // (clock rounding) counts only its overlap.
  for (auto& [thread, list] : host_by_thread) {
    std::sort(list.begin(), list.end(), [](const ProfiledEvent* a, const ProfiledEvent* b) {
      return a->start_us != b->start_us ? a->start_us < b->start_us : a->duration_us > b->duration_us;
    });
    std::vector<int64_t> self(list.size());
    std::vector<size_t> stack;
    std::vector<ProfileTotal> scope_of(list.size());  // per event that is a scope: what nests in it
    std::vector<size_t> open_scopes;                  // indices into list, innermost last
    for (size_t k = 0; k < list.size(); ++k) {
      const ProfiledEvent& event = *list[k];
      const int64_t begin = event.start_us, end = EndUs(event);
      self[k] = end - begin;
      while (!stack.empty() && EndUs(*list[stack.back()]) <= begin) {
        if (!open_scopes.empty() && open_scopes.back() == stack.back()) open_scopes.pop_back();
        stack.pop_back();
      }
      if (!stack.empty()) self[stack.back()] -= std::min(end, EndUs(*list[stack.back()])) - begin;
      const bool launch = IsLaunch(event.name), wait = IsWait(event.name);
      for (size_t scope : open_scopes) {
        scope_of[scope].launches += launch ? 1 : 0;
        scope_of[scope].waits += wait ? 1 : 0;
        scope_of[scope].wait_ms += wait ? (end - begin) * 1e-3 : 0.0;
      }
      stack.push_back(k);
      if (absl::StartsWith(event.name, kProfileScopePrefix)) open_scopes.push_back(k);
    }
    for (size_t k = 0; k < list.size(); ++k) {
      Add(&host, list[k]->name, std::max<int64_t>(self[k], 0));
      if (!absl::StartsWith(list[k]->name, kProfileScopePrefix)) continue;
      Add(&scopes, list[k]->name, EndUs(*list[k]) - list[k]->start_us);
      ProfileTotal& total = scopes[list[k]->name];
      total.launches += scope_of[k].launches;
      total.waits += scope_of[k].waits;
      total.wait_ms += scope_of[k].wait_ms;
    }
  }
  summary.device = Sorted(device);
  summary.host = Sorted(host);
  summary.scopes = Sorted(scopes);
  summary.device_scopes = Sorted(device_scopes);
  return summary;
}

std::string ProfileToChromeTrace(const std::vector<ProfiledEvent>& events) {
  std::string json = "{\"traceEvents\":[";
  bool first = true;
  for (const ProfiledEvent& event : events) {
    absl::StrAppendFormat(&json,
                          "%s\n{\"name\":\"%s\",\"ph\":\"X\",\"ts\":%d,\"dur\":%d,\"pid\":%d,\"tid\":%d}",
                          first ? "" : ",", JsonEscaped(event.name), event.start_us, event.duration_us,
                          event.on_device ? 1 : 0, event.thread);
    first = false;
  }
  json += "\n]}\n";
  return json;
}

}  // namespace hislam
