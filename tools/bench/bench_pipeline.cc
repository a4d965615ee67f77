// hislam_bench_pipeline: the whole system at camera rate on one machine (a benchmark, not a test). The
// tracker (frontend + JDSA, the loop-closure backend in its own thread) runs on the calling thread and the
// neural mapper in a second thread, fed the tracker's map updates as the services feed the mapper process;
// both on --device.
//
//   hislam_bench_pipeline [--device cpu|cuda[:N]] [--config deploy/config/tracker_default.yaml ...]
//                         [--width 512 --height 384] [--sequence-frames 600] [--frames F] [--seed 7]
//                         [--loops 2]
//                         [--loop-closure on|off] [--no-refine] [--mesh-metrics] [--native-rate]
//                         [--mapper-stream current|own] [--mapper-device cuda:1]
//                         [--tracker-stream high|current] [--loop-stream own|tracker] [--mapping on|off]
//                         [--profile-frames N [--profile-start F] [--profile-trace trace.json]]
//                         [--frame-log frames.txt]
//
// A generated room (the two-lap path of the loop-closure tests, so that a loop is closed: --loops laps in
// --sequence-frames frames), of which the first --frames frames (default all) are rendered before anything is
// timed and then run. Prints `key value` lines:
//   fps_end_to_end            frames / wall time from the first frame in to the last pose out, with the
//                             mapper and the backend running beside the tracker
//   frame_ms_mean/p50/p95/max latency of one frame (Track(): frame in, pose out)
//   frame_ms_max_index        the frame of the maximum
//   frame_ms_keyframe_mean, frame_ms_other_mean
//                             the mean over the frames that became keyframes and over the others
//   stage_ms_per_frame_*      the frontend's stages (motion filter, matcher, BA, JDSA) per frame while
//                             streaming
//   keyframes, keyframes_per_second
//   mapping_ms_per_10_iterations, mapping_iterations
//   mapping_fused_iterations <field> <loss>
//                             iterations through the fused field and rendering-and-loss kernels
//   mapping_updates, mapping_updates_coalesced
//                             (updates the mapper took together because it was still busy with an earlier
//                             one), mapping_sync_ms_mean (feeding one update's keyframe states to the map,
//                             apart from its iterations)
//   pgba_runs, pgba_ms_mean   Sim(3) PGBA per loop closure
//   finish_seconds            end of sequence: final BA, trajectory filler, final mapping and the mesh
//   ate_rmse_m, ate_keyframes_rmse_m (Sim(3)-aligned against the generator's poses); with --mesh-metrics
//                             mesh_accuracy_cm, mesh_completion_ratio_pct, mesh_precision_pct
//   peak_rss_mb               resident memory of the process
//   gpu_memory_peak_mib       CUDA builds on a CUDA device: device-wide memory in use, sampled every 10 ms,
//                             minus what was in use before the sessions were created but after the CUDA
//                             context was made (so it includes the caching allocator's reserve, not the
//                             context's few hundred MiB; nvidia-smi shows both)
//   gpu_allocated_peak_mib, gpu_reserved_peak_mib, gpu_reserved_end_mib, gpu_allocator_segments,
//   gpu_allocator_retries     the same device's caching-allocator counters (common/pipeline/
//                             cuda_allocator_stats.h): live tensors at most, held from the driver at most and
//                             at the end, segments held at the end, allocations retried after freeing the
//                             cache
//   cuda_allocator_settings   PYTORCH_CUDA_ALLOC_CONF as the run had it (ApplyCudaAllocatorDefaults; "none":
//                             unset or empty, libtorch's default)
// --native-rate feeds the frames at the sequence's frame rate instead of as fast as the tracker takes them.
// --mapper-stream own (the default) puts the mapper's CUDA work on a stream of its own
// (MapperSessionOptions:: own_cuda_stream); current leaves it on the thread's current stream, shared with the
// tracker. --tracker-stream high (the default) queues the tracker's CUDA work on a high-priority stream
// (TrackerSessionOptions::high_priority_cuda_stream); current leaves it on the thread's current stream.
// --loop-stream own (the default) queues the in-process loop closure's CUDA work on a normal-priority stream
// of its own (TrackerSessionOptions::own_loop_closure_cuda_stream); tracker on the tracker's stream.
// --mapping off runs the tracker and the backend alone (the map updates are dropped, no mapper session is
// made; the mapping_* keys are then 0 and there is no mesh): the frontend's rate without a mapper beside it.
// --mapper-device puts the mapper on another device (e.g. a second GPU; default: --device); the map
// updates are host data, so nothing else changes. gpu_memory_peak_mib is then the tracker's device only.
// --profile-frames N records libtorch's operator profile (common/pipeline/operator_profile.h) of the tracker
// thread over frames [F, F + N) (F: --profile-start) and, on a CUDA device, every kernel of the process in
// that time (the mapper's too), and prints, after the lines above:
//   profile_frames, profile_window_ms, profile_device_busy_ms (union of the kernels' and copies' intervals),
//   profile_device_busy_pct, profile_device_events, profile_host_events
//   profile_scope <ms> <calls> <launches> <waits> <wait_ms> <name>
//                                          the code's marked scopes (hislam.*), inclusive, with the kernel
//                                          launches and the waits for the device (synchronisations) in them
//   profile_device_scope <ms> <count> <name>  a scope's device-side span (first to last kernel in it)
//   profile_device <ms> <count> <name>     device time per kernel name (top --profile-top)
//   profile_host_self <ms> <count> <name>  the tracker thread's self time per operator, scope or CUDA
//                                          runtime call (a synchronisation shows as its waiting time)
// Profiling slows the run (every operator is recorded), so the timings above are not benchmark figures in
// such a run. --profile-trace also writes the events as a Chrome trace (chrome://tracing, Perfetto).
// --frame-log writes a line per frame: index, latency (ms), 1 if it became a keyframe else 0.
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#ifdef HISLAM_HAVE_CUDART
#include <cuda_runtime_api.h>
#endif

#include "absl/strings/str_format.h"
#include "common/core/allocator.h"
#include "common/core/timer.h"
#include "common/eval/mesh_metrics.h"
#include "common/eval/trajectory_metrics.h"
#include "common/io/image_codec.h"
#include "common/pipeline/cuda_allocator_stats.h"
#include "common/pipeline/mapper_session.h"
#include "common/pipeline/operator_profile.h"
#include "common/pipeline/tracker_session.h"
#include "common/synth/sequence.h"
#include "tools/bench/profile_print.h"

namespace hislam {
namespace {

// The mapper beside the tracker: map updates are applied in order in this thread. While it is busy, newer
// non-final updates replace queued ones (their states are all current keyframes; a global update stays a
// global update), so a slow mapper lags instead of piling up work.
class MappingThread {
 public:
  // session null: updates are dropped.
  explicit MappingThread(MapperSession* session) : session_(session), thread_([this] { Run(); }) {}
  ~MappingThread() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }

  void Push(std::vector<MapUpdate> updates) {
    if (session_ == nullptr) return;
    std::lock_guard<std::mutex> lock(mutex_);
    for (MapUpdate& update : updates) {
      if (!queue_.empty() && queue_.back().kind != MapUpdate::Kind::kFinal &&
          update.kind != MapUpdate::Kind::kFinal) {
        if (queue_.back().kind == MapUpdate::Kind::kGlobalUpdate)
          update.kind = MapUpdate::Kind::kGlobalUpdate;
        queue_.back() = std::move(update);
        ++coalesced_;
      } else {
        queue_.push_back(std::move(update));
      }
    }
    wake_.notify_all();
  }

  // Waits until every pushed update was applied; the first error, if any.
  absl::Status Drain() {
    std::unique_lock<std::mutex> lock(mutex_);
    idle_.wait(lock, [&] { return queue_.empty() && !busy_; });
    return status_;
  }
  int64_t applied() const { return applied_.load(); }
  int64_t coalesced() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return coalesced_;
  }

 private:
  void Run() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (true) {
      wake_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping
      MapUpdate update = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
      lock.unlock();
      absl::Status status;
      switch (update.kind) {
        case MapUpdate::Kind::kKeyframes:
          status = session_->OnKeyframes(update.states);
          break;
        case MapUpdate::Kind::kGlobalUpdate:
          status = session_->OnGlobalUpdate(update.states);
          break;
        case MapUpdate::Kind::kFinal:
          status = session_->OnFinal(update.states);
          break;
      }
      ++applied_;
      lock.lock();
      busy_ = false;
      if (!status.ok() && status_.ok()) status_ = status;
      if (queue_.empty()) idle_.notify_all();
    }
  }

  MapperSession* session_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  std::deque<MapUpdate> queue_;
  bool busy_ = false, stop_ = false;
  absl::Status status_;
  int64_t coalesced_ = 0;
  std::atomic<int64_t> applied_{0};
  std::thread thread_;
};

// Peak device-wide memory in use on one CUDA device, sampled in a thread (CUDA builds only).
class GpuMemorySampler {
 public:
  explicit GpuMemorySampler(int device_index) {
#ifdef HISLAM_HAVE_CUDART
    if (device_index < 0) return;
    baseline_ = InUse(device_index);
    if (baseline_ < 0) return;
    peak_ = baseline_;
    thread_ = std::thread([this, device_index] {
      while (!stop_.load()) {
        const int64_t used = InUse(device_index);
        if (used > peak_.load()) peak_.store(used);
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    });
#endif
  }
  ~GpuMemorySampler() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  // MiB above the baseline; negative when not measured.
  double PeakMib() const { return baseline_ < 0 ? -1.0 : (peak_.load() - baseline_) / (1024.0 * 1024.0); }

 private:
#ifdef HISLAM_HAVE_CUDART
  static int64_t InUse(int device_index) {
    if (cudaSetDevice(device_index) != cudaSuccess) return -1;
    size_t free_bytes = 0, total_bytes = 0;
    if (cudaMemGetInfo(&free_bytes, &total_bytes) != cudaSuccess) return -1;
    return static_cast<int64_t>(total_bytes - free_bytes);
  }
#endif
  int64_t baseline_ = -1;
  std::atomic<int64_t> peak_{-1};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// -1 for the CPU, N for cuda:N (0 for cuda).
int CudaIndex(const std::string& device) {
  if (device.rfind("cuda", 0) != 0) return -1;
  return device.size() > 5 ? std::stoi(device.substr(5)) : 0;
}

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const size_t i = std::min(values.size() - 1, static_cast<size_t>(q * (values.size() - 1) + 0.5));
  return values[i];
}

struct ProfileRequest {
  int start = 100;  // first profiled frame (clipped to the run)
  int frames = 0;   // 0: no profile
  int top = 25;     // lines per table
  std::string trace_path;
};

int Run(const std::vector<std::string>& config_paths, const std::string& device, int width, int height,
        int sequence_frames, int frames, uint64_t seed, int loops, const std::string& loop_closure,
        bool refine, bool mesh_metrics, bool native_rate, bool own_mapper_stream,
        const std::string& mapper_device, const ProfileRequest& profile, const std::string& frame_log,
        bool high_priority_tracker_stream, bool own_loop_stream, bool mapping_on) {
  SynthOptions synth;
  synth.seed = seed;
  synth.num_frames = sequence_frames;
  if (frames <= 0 || frames > sequence_frames) frames = sequence_frames;
  synth.path.num_loops = loops;
  synth.camera.width = width;
  synth.camera.height = height;
  synth.scene.texel_size_m = 0.01;
  auto sequence = SyntheticSequence::Create(synth);
  if (!sequence.ok()) {
    std::fprintf(stderr, "hislam_bench_pipeline: %s\n", sequence.status().ToString().c_str());
    return 1;
  }
  std::vector<SynthFrame> rendered;
  rendered.reserve(frames);
  Trajectory ground_truth;
  for (int i = 0; i < frames; ++i) {
    auto frame = (*sequence)->RenderFrame(i);
    if (!frame.ok()) {
      std::fprintf(stderr, "hislam_bench_pipeline: %s\n", frame.status().ToString().c_str());
      return 1;
    }
    frame->depth = DepthImage();  // not needed: keep the memory figure the pipeline's
    ground_truth.push_back({frame->timestamp_ns, frame->world_from_camera});
    rendered.push_back(*std::move(frame));
  }
  std::printf("device %s\nmapper_device %s\nwidth %d\nheight %d\nframes %d\nmapper_stream %s\n",
              device.c_str(), mapper_device.c_str(), width, height, frames,
              own_mapper_stream ? "own" : "current");
  std::printf("tracker_stream %s\nloop_stream %s\nmapping %s\n",
              high_priority_tracker_stream ? "high" : "current", own_loop_stream ? "own" : "tracker",
              mapping_on ? "on" : "off");

  GpuMemorySampler gpu_memory(CudaIndex(device));
  TrackerSessionOptions tracker_options;
  tracker_options.config_paths = config_paths;
  tracker_options.device = device;
  tracker_options.refine = refine;
  tracker_options.high_priority_cuda_stream = high_priority_tracker_stream;
  tracker_options.own_loop_closure_cuda_stream = own_loop_stream;
  if (loop_closure != "config") tracker_options.loop_closure = loop_closure == "on";
  auto tracker = TrackerSession::Create(tracker_options, (*sequence)->calibration());
  if (!tracker.ok()) {
    std::fprintf(stderr, "hislam_bench_pipeline: %s\n", tracker.status().ToString().c_str());
    return 1;
  }
  MapperSessionOptions mapper_options;
  mapper_options.config_paths = config_paths;
  mapper_options.device = mapper_device;
  mapper_options.own_cuda_stream = own_mapper_stream;
  std::unique_ptr<MapperSession> mapper;  // null with --mapping off
  if (mapping_on) {
    auto created = MapperSession::Create(mapper_options, (*tracker)->tracking_calibration());
    if (!created.ok()) {
      std::fprintf(stderr, "hislam_bench_pipeline: %s\n", created.status().ToString().c_str());
      return 1;
    }
    mapper = *std::move(created);
  }
  std::printf("tracking_width %d\ntracking_height %d\n", (*tracker)->tracking_calibration().width,
              (*tracker)->tracking_calibration().height);
  MappingThread mapping(mapper.get());

  std::vector<double> frame_ms;
  std::vector<bool> frame_is_keyframe;
  frame_ms.reserve(frames);
  const int profile_start = std::min(profile.start, frames - 1);
  const int profile_end = std::min(frames, profile_start + profile.frames);
  std::vector<ProfiledEvent> profile_events;
  auto stop_profile = [&]() -> bool {
    absl::StatusOr<std::vector<ProfiledEvent>> events = StopOperatorProfile();
    if (!events.ok()) {
      std::fprintf(stderr, "hislam_bench_pipeline: %s\n", events.status().ToString().c_str());
      return false;
    }
    profile_events = *std::move(events);
    return true;
  };
  const Timer wall;
  for (int i = 0; i < frames; ++i) {
    if (profile.frames > 0 && i == profile_start) {
      if (absl::Status s = StartOperatorProfile(CudaIndex(device) >= 0); !s.ok()) {
        std::fprintf(stderr, "hislam_bench_pipeline: %s\n", s.ToString().c_str());
        return 1;
      }
    }
    if (profile.frames > 0 && i == profile_end && !stop_profile()) return 1;
    if (native_rate) {
      const double due = (rendered[i].timestamp_ns - rendered[0].timestamp_ns) * 1e-9;
      const double wait = due - wall.ElapsedSeconds();
      if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
    }
    const Timer frame_timer;
    auto result = (*tracker)->Track(rendered[i].timestamp_ns, rendered[i].rgb);
    if (!result.ok()) {
      std::fprintf(stderr, "hislam_bench_pipeline: frame %d: %s\n", i, result.status().ToString().c_str());
      return 1;
    }
    frame_ms.push_back(frame_timer.ElapsedMilliseconds());
    frame_is_keyframe.push_back(result->is_keyframe);
    mapping.Push((*tracker)->TakeMapUpdates());
  }
  const double streaming_seconds = wall.ElapsedSeconds();
  if (profile.frames > 0 && profile_end == frames && !stop_profile()) return 1;
  const TrackerSessionStats streaming = (*tracker)->stats();  // the stages while streaming (not Finish's)
  const Timer finish_timer;
  if (absl::Status s = (*tracker)->Finish(); !s.ok()) {
    std::fprintf(stderr, "hislam_bench_pipeline: finish: %s\n", s.ToString().c_str());
    return 1;
  }
  mapping.Push((*tracker)->TakeMapUpdates());
  if (absl::Status s = mapping.Drain(); !s.ok()) {
    std::fprintf(stderr, "hislam_bench_pipeline: mapping: %s\n", s.ToString().c_str());
    return 1;
  }
  const absl::StatusOr<TriangleMesh> mesh =
      mapper != nullptr ? mapper->Mesh() : absl::FailedPreconditionError("no map (--mapping off)");
  const double finish_seconds = finish_timer.ElapsedSeconds();

  const TrackerSessionStats stats = (*tracker)->stats();
  const MapperSessionStats map_stats = mapper != nullptr ? mapper->stats() : MapperSessionStats();
  double mean_ms = 0.0;
  for (double ms : frame_ms) mean_ms += ms / frames;
  std::printf("fps_end_to_end %.2f\n", frames / streaming_seconds);
  std::printf("frame_ms_mean %.2f\nframe_ms_p50 %.2f\nframe_ms_p95 %.2f\nframe_ms_max %.2f\n", mean_ms,
              Percentile(frame_ms, 0.5), Percentile(frame_ms, 0.95), Percentile(frame_ms, 1.0));
  {
    double keyframe_sum = 0.0, other_sum = 0.0;
    int keyframe_count = 0;
    for (int i = 0; i < frames; ++i) {
      (frame_is_keyframe[i] ? keyframe_sum : other_sum) += frame_ms[i];
      keyframe_count += frame_is_keyframe[i] ? 1 : 0;
    }
    const int other_count = frames - keyframe_count;
    std::printf("frame_ms_max_index %d\n",
                static_cast<int>(std::max_element(frame_ms.begin(), frame_ms.end()) - frame_ms.begin()));
    std::printf("frame_ms_keyframe_mean %.2f\nframe_ms_other_mean %.2f\n",
                keyframe_count > 0 ? keyframe_sum / keyframe_count : 0.0,
                other_count > 0 ? other_sum / other_count : 0.0);
  }
  std::printf("stage_ms_per_frame_motion_filter %.2f\nstage_ms_per_frame_matcher %.2f\n",
              streaming.frontend.motion_filter_ms / frames, streaming.frontend.matcher_ms / frames);
  std::printf("stage_ms_per_frame_ba %.2f\nstage_ms_per_frame_jdsa %.2f\n", streaming.frontend.ba_ms / frames,
              streaming.frontend.jdsa_ms / frames);
  std::printf("keyframes %lld\nkeyframes_per_second %.2f\n", static_cast<long long>(stats.keyframes),
              streaming.keyframes / streaming_seconds);
  std::printf("mapping_fused_iterations %lld %lld\n",
              static_cast<long long>(map_stats.fused_field_iterations),
              static_cast<long long>(map_stats.fused_loss_iterations));
  std::printf("mapping_iterations %lld\nmapping_ms_per_10_iterations %.1f\n",
              static_cast<long long>(map_stats.iterations),
              map_stats.iterations > 0 ? 1e4 * map_stats.mapping_seconds / map_stats.iterations : 0.0);
  std::printf("mapping_sync_ms_mean %.1f\n",
              map_stats.syncs > 0 ? 1e3 * map_stats.sync_seconds / map_stats.syncs : 0.0);
  std::printf("mapping_updates %lld\nmapping_updates_coalesced %lld\n",
              static_cast<long long>(mapping.applied()), static_cast<long long>(mapping.coalesced()));
  std::printf("loops_accepted %lld\npgba_runs %lld\npgba_ms_mean %.1f\n",
              static_cast<long long>(stats.loops_accepted), static_cast<long long>(stats.pgba_runs),
              stats.pgba_runs > 0 ? 1e3 * stats.pgba_seconds / stats.pgba_runs : 0.0);
  std::printf("finish_seconds %.2f\n", finish_seconds);

  auto ate = EvaluateTrajectory(ground_truth, (*tracker)->FullTrajectory());
  auto ate_keyframes = EvaluateTrajectory(ground_truth, (*tracker)->KeyframeTrajectory());
  if (ate.ok()) std::printf("ate_rmse_m %.5f\n", ate->ate_m.rmse);
  if (ate_keyframes.ok()) std::printf("ate_keyframes_rmse_m %.5f\n", ate_keyframes->ate_m.rmse);
  if (mesh_metrics && mesh.ok() && ate.ok()) {
    MeshMetricsOptions options;
    options.estimate_transform = ate->reference_from_estimate.Matrix();
    auto metrics = EvaluateMesh(*mesh, (*sequence)->GroundTruthMesh(), options);
    if (metrics.ok()) {
      std::printf("mesh_accuracy_cm %.2f\nmesh_completion_ratio_pct %.1f\nmesh_precision_pct %.1f\n",
                  metrics->accuracy_cm, metrics->completion_ratio_pct, metrics->precision_pct);
    } else {
      std::fprintf(stderr, "hislam_bench_pipeline: mesh metrics: %s\n", metrics.status().ToString().c_str());
    }
  } else if (!mesh.ok() && mapper != nullptr) {
    std::fprintf(stderr, "hislam_bench_pipeline: mesh: %s\n", mesh.status().ToString().c_str());
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  std::printf("peak_rss_mb %.1f\n", usage.ru_maxrss / 1024.0);
  const double gpu_mib = gpu_memory.PeakMib();
  if (gpu_mib >= 0) std::printf("gpu_memory_peak_mib %.0f\n", gpu_mib);
  if (CudaIndex(device) >= 0) {
    if (absl::StatusOr<CudaAllocatorStats> stats = QueryCudaAllocatorStats(CudaIndex(device)); stats.ok()) {
      std::printf(
          "gpu_allocated_peak_mib %.0f\ngpu_reserved_peak_mib %.0f\ngpu_reserved_end_mib %.0f\n"
          "gpu_allocator_segments %lld\ngpu_allocator_retries %lld\n",
          stats->allocated_peak_mib, stats->reserved_peak_mib, stats->reserved_mib,
          static_cast<long long>(stats->segments), static_cast<long long>(stats->alloc_retries));
    }
  }
  if (!frame_log.empty()) {
    std::string lines;
    for (int i = 0; i < frames; ++i) {
      lines += absl::StrFormat("%d %.3f %d\n", i, frame_ms[i], frame_is_keyframe[i] ? 1 : 0);
    }
    if (absl::Status s = WriteFileBytes(frame_log, std::vector<uint8_t>(lines.begin(), lines.end()));
        !s.ok()) {
      std::fprintf(stderr, "hislam_bench_pipeline: %s\n", s.ToString().c_str());
      return 1;
    }
  }
  if (profile.frames > 0) {
    PrintProfile(profile_events, "profile_frames", profile_end - profile_start, profile.top);
    if (!profile.trace_path.empty()) {
      const std::string json = ProfileToChromeTrace(profile_events);
      if (absl::Status s = WriteFileBytes(profile.trace_path, std::vector<uint8_t>(json.begin(), json.end()));
          !s.ok()) {
        std::fprintf(stderr, "hislam_bench_pipeline: %s\n", s.ToString().c_str());
        return 1;
      }
    }
  }
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  const std::string cuda_allocator_settings =
      hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  CLI::App app("hislam_bench_pipeline: tracker, backend and mapper together on a generated room");
  std::vector<std::string> config_paths = {std::string(HISLAM_SOURCE_DIR) +
                                           "/deploy/config/tracker_default.yaml"};
  std::string device = "cpu", loop_closure = "config", mapper_stream = "own";
  int width = 512, height = 384, sequence_frames = 600, frames = 0, loops = 2;
  uint64_t seed = 7;
  bool no_refine = false, mesh_metrics = false, native_rate = false;
  app.add_option("--config", config_paths, "YAML files, later ones override earlier ones")
      ->capture_default_str();
  app.add_option("--device", device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--width", width, "image width")->check(CLI::Range(64, 4096))->capture_default_str();
  app.add_option("--height", height, "image height")->check(CLI::Range(48, 4096))->capture_default_str();
  app.add_option("--sequence-frames", sequence_frames, "frames of the whole generated path")
      ->check(CLI::Range(10, 100000))
      ->capture_default_str();
  app.add_option("--frames", frames, "frames to run from its start (0: all)")->check(CLI::Range(0, 100000));
  app.add_option("--seed", seed, "room seed")->capture_default_str();
  app.add_option("--loops", loops, "laps of the camera path")
      ->check(CLI::Range(1, 10))
      ->capture_default_str();
  app.add_option("--loop-closure", loop_closure, "on|off|config")
      ->check(CLI::IsMember({"on", "off", "config"}))
      ->capture_default_str();
  app.add_flag("--no-refine", no_refine, "skip the trajectory filler at the end");
  app.add_flag("--mesh-metrics", mesh_metrics, "evaluate the final mesh against the generated room");
  app.add_flag("--native-rate", native_rate, "feed frames at the sequence's frame rate");
  app.add_option("--mapper-stream", mapper_stream, "current|own: the mapper's CUDA stream")
      ->check(CLI::IsMember({"current", "own"}))
      ->capture_default_str();
  hislam::ProfileRequest profile;
  app.add_option("--profile-frames", profile.frames, "frames to profile (0: none)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  app.add_option("--profile-start", profile.start, "first profiled frame")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  app.add_option("--profile-top", profile.top, "lines per profile table")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  app.add_option("--profile-trace", profile.trace_path, "write the profile as a Chrome trace (JSON)");
  std::string mapper_device, frame_log, tracker_stream = "high", loop_stream = "own", mapping = "on";
  app.add_option("--tracker-stream", tracker_stream, "high|current: the tracker's CUDA stream")
      ->check(CLI::IsMember({"high", "current"}))
      ->capture_default_str();
  app.add_option("--loop-stream", loop_stream, "own|tracker: the loop closure's CUDA stream")
      ->check(CLI::IsMember({"own", "tracker"}))
      ->capture_default_str();
  app.add_option("--mapping", mapping, "on|off: run the mapper beside the tracker")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  app.add_option("--mapper-device", mapper_device, "the mapper's device (default: --device)");
  app.add_option("--frame-log", frame_log, "write each frame's latency and keyframe flag to this file");
  CLI11_PARSE(app, argc, argv);
  if (mapper_device.empty()) mapper_device = device;
  for (const std::string& name : {device, mapper_device}) {
    if (!std::regex_match(name, std::regex("cpu|cuda(:[0-9]+)?"))) {
      std::fprintf(stderr, "hislam_bench_pipeline: --device and --mapper-device must be cpu, cuda or cuda:N\n");
      return 2;
    }
  }
  // "none": libtorch's own default (the variable unset or empty).
  std::printf("cuda_allocator_settings %s\n",
              cuda_allocator_settings.empty() ? "none" : cuda_allocator_settings.c_str());
  return hislam::Run(config_paths, device, width, height, sequence_frames, frames, seed, loops, loop_closure,
                     !no_refine, mesh_metrics, native_rate, mapper_stream == "own", mapper_device, profile,
                     frame_log, tracker_stream == "high", loop_stream == "own", mapping == "on");
}
