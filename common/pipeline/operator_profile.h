// Operator-level profile of a stretch of a run, for the benchmarks: libtorch's profiler records every
// operator the calling thread runs, the scopes the SLAM code marks (RECORD_USER_SCOPE with names that start
// with kProfileScopePrefix, such as "hislam.dense_ba.linearize"), and in CUDA builds every kernel and copy
// the device runs for any thread of the process, with the CUDA runtime calls (launches, synchronisations) of
// the profiled thread. Why: the per-stage wall clock of the benchmarks says where the frame time goes, not
// whether the GPU was busy in it or waiting for launches and host round trips, and that decides what to fuse.
//
// Torch-free header (the gRPC side and the benchmarks include it); the profiler itself runs in
// hislam_sessions. One profile at a time per process.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

struct ProfiledEvent {
  std::string name;
  bool on_device = false;  // a kernel, copy or memset the GPU ran; else host work of the profiled thread
  int64_t start_us = 0;
  int64_t duration_us = 0;
  uint64_t thread = 0;  // the profiler's id of the host thread (0 for device events)
};

// Starts recording on the calling thread; with_cuda adds the device's activity (CUDA builds on a CUDA
// device). FailedPrecondition if a profile is already running, Unavailable if this libtorch cannot profile.
absl::Status StartOperatorProfile(bool with_cuda);
// Stops the profile started on this thread and returns its events (start times relative to the first).
absl::StatusOr<std::vector<ProfiledEvent>> StopOperatorProfile();

struct ProfileTotal {
  std::string name;
  double milliseconds = 0.0;  // device events: their time; host events: their self time; scopes: inclusive
  int64_t count = 0;
  // Scopes only: the CUDA runtime calls nested in them, kernel launches and waits for the device (stream,
  // device and event synchronisations, synchronous copies), and the time spent waiting.
  int64_t launches = 0;
  int64_t waits = 0;
  double wait_ms = 0.0;
};

struct ProfileSummary {
  double window_ms = 0.0;       // first start to last end over all events
  double device_busy_ms = 0.0;  // union of the device events' intervals
  int64_t device_events = 0;
  int64_t host_events = 0;
  // Sorted by time, largest first. Host: self time (an event's duration minus that of the events nested
  // in it on the same thread), so the entries add up to the thread's profiled time without double counting.
  std::vector<ProfileTotal> device;
  std::vector<ProfileTotal> host;
  // The marked scopes (names that start with kProfileScopePrefix): inclusive time.
  std::vector<ProfileTotal> scopes;
  // Their device-side spans as CUDA builds record them (from the first to the last kernel launched in the
  // scope, gaps included); not counted as device work above.
  std::vector<ProfileTotal> device_scopes;
};

// Events whose name starts with this are the SLAM code's own scopes.
inline constexpr char kProfileScopePrefix[] = "hislam.";

ProfileSummary SummarizeProfile(const std::vector<ProfiledEvent>& events);

// Chrome trace format ("traceEvents" of complete events), for chrome://tracing or Perfetto.
std::string ProfileToChromeTrace(const std::vector<ProfiledEvent>& events);

}  // namespace hislam
