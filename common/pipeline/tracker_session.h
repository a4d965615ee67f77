// One camera's tracking pipeline behind a torch-free interface, for the tracker service (services/tracker):
// frame preparation (undistortion, resize to the tracking resolution), the frontend (keyframes, dense BA,
// JDSA), the loop-closure backend beside it in its own thread (LoopClosureWorker), the end of the sequence
// (last keyframe, final global BA, final loop search, the trajectory filler) and the keyframe states the
// mapper needs, as a queue of map updates. hislam_run runs the same parts on a dataset.
//
// The header names no torch type, so that translation units which include generated protobuf headers can
// use it (the CUDA libtorch ships its own protobuf headers; ../shared/notes/gpu-machine.md).
//
// Not thread-safe: the service serialises calls per session.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/io/trajectory.h"
#include "common/pipeline/backend_session.h"
#include "common/tracking/frontend_stats.h"
#include "common/tracking/keyframe_state.h"

namespace hislam {

class PriorModel;  // common/priors/prior_model.h (torch types)

struct TrackerSessionOptions {
  // YAML files (deploy/config/tracker_default.yaml's keys), later ones override earlier ones, then
  // config_overrides (YAML text, e.g. a client's per-session settings). Empty: the built-in defaults.
  std::vector<std::string> config_paths;
  std::string config_overrides;
  std::string device = "cpu";  // cpu, cuda or cuda:N
  // Overrides loop_closure.enabled when set.
  std::optional<bool> loop_closure;
  // Loop closure in another process (the backend service) instead of a thread here: the caller takes
  // snapshots (MakeBackendSnapshot), has them processed and hands the outputs back (ApplyBackendOutput), and
  // runs the final passes before Finish(). Default false.
  bool external_loop_closure = false;
  // Re-track every non-keyframe against its final keyframes at Finish (DROID's trajectory filler). Keeps
  // each frame's tracking-resolution image until then (memory_bytes() counts them). Default true.
  bool refine = true;
  // Monocular depth and normal priors (HI-SLAM Sec. III-B): the network is run on each frame that becomes
  // a keyframe, at the tracking resolution; the JDSA then aligns its depth (use_depth_priors) and the
  // normals go with the keyframe states to the mapper. Null (the default): no priors. One model may serve
  // many sessions (LoadSessionPriorModel).
  std::shared_ptr<PriorModel> prior_model;
  // On a CUDA device: queue the frontend's work (and its in-process loop-closure worker's, unless that has
  // its own, own_loop_closure_cuda_stream) on a high-priority stream of torch's pool instead of the stream
  // current when the session is made. Why: the tracker launches
  // many small kernels one after another and waits for some of them, while the mapper (MapperSessionOptions::
  // own_cuda_stream, a normal-priority stream) keeps the GPU full with large ones; at equal priority a
  // tracker kernel waits until every block of the mapper kernel queued before it has started, at high
  // priority the block scheduler starts the tracker's blocks first as soon as an SM is free. Every call of
  // the session runs under that stream, so nothing else changes. False: the session (and a worker without a
  // stream of its own) keeps the stream current on the creating thread when the session is made. No effect on
  // the CPU. Default true.
  bool high_priority_cuda_stream = true;
  // On a CUDA device: the in-process loop-closure worker queues its loop searches and PGBAs on a
  // normal-priority pool stream of its own instead of the frontend's stream. Why: on the frontend's stream
  // the PGBA's kernels queue between the tracker's, and each of the PGBA's downloads (a few per
  // Levenberg-Marquardt iteration) also waits for all tracker work queued before it; on its own stream it
  // waits only for its own work, and at lower priority its kernels fill the SMs the tracker leaves idle.
  // Each snapshot is ordered after the frontend's work by an event (LoopClosureWorkerOptions::stream).
  // Measured (hislam_bench_pipeline --mesh-metrics, two laps, 2 PGBAs; five pairs on three machines, H200
  // and H100): PGBA 96 to 149 ms on its own stream against 84 to 223 ms on the frontend's. The ranges
  // overlap (the best case ran on the frontend's stream), but the slow tail (223 ms, over issue 8's 200 ms)
  // did not come on its own stream; frames per second and ATE the same within run-to-run noise. Default true.
  // False: the frontend's stream. No effect on the CPU.
  bool own_loop_closure_cuda_stream = true;
};

// Loads a TorchScript prior network (common/priors/prior_model.h) with the prior_model_* keys of the YAML
// files, on `device`, for TrackerSessionOptions::prior_model. NotFound / InvalidArgument as PriorModel::Load.
absl::StatusOr<std::shared_ptr<PriorModel>> LoadSessionPriorModel(
    const std::string& path, const std::vector<std::string>& config_paths, const std::string& device);

struct FrameTrackResult {
  int64_t frame_index = -1;
  bool is_keyframe = false;
  bool tracking = false;  // false during the warm-up (poses are provisional then)
  Se3d world_from_camera;
  int64_t num_keyframes = 0;
  double milliseconds = 0.0;
};

// What the mapper must take after a call, in order. `states` are all current keyframes (those missing from
// it were dropped by the frontend).
struct MapUpdate {
  enum class Kind { kKeyframes, kGlobalUpdate, kFinal };
  Kind kind = Kind::kKeyframes;
  std::vector<KeyframeState> states;
};

struct TrackerSessionStats {
  int64_t frames = 0;
  int64_t keyframes = 0;
  int64_t loops_accepted = 0;
  int64_t pgba_runs = 0;
  double pgba_seconds = 0.0;
  int64_t stale_corrections = 0;   // PGBA corrections dropped: another one was applied after their snapshot
  double loop_wait_seconds = 0.0;  // tracking waited for the in-process backend (apply_after_keyframes)
  double tracking_seconds = 0.0;   // Track() calls
  double finish_seconds = 0.0;    // Finish()
  // The frontend's own: stage times over all Track() calls (motion filter, matching, BA, JDSA) and, with a
  // prior model, the keyframes that got priors and the model's failures (those keyframes are kept without
  // priors) with the last message.
  FrontendStats frontend;
};

class TrackerSession {
 public:
  // input_calibration: the frames' size and intrinsics as the client sends them (distortion allowed).
  // InvalidArgument for a bad calibration or configuration, FailedPrecondition for an unavailable device.
  static absl::StatusOr<std::unique_ptr<TrackerSession>> Create(const TrackerSessionOptions& options,
                                                                const CameraCalibration& input_calibration);
  ~TrackerSession();

  // The resolution the frontend and the mapper work at (after undistortion and resize).
  const CameraCalibration& tracking_calibration() const;
  const CameraCalibration& input_calibration() const;

  // One frame at the input calibration's size, timestamps strictly increasing. InvalidArgument for a wrong
  // size or timestamp (the session stays usable); FailedPrecondition after Finish().
  absl::StatusOr<FrameTrackResult> Track(int64_t timestamp_ns, const RgbImage& image);

  // End of the sequence: final loop search, last keyframe and global BA, the trajectory filler; queues the
  // final map update. Idempotent.
  absl::Status Finish();
  bool finished() const;

  // External loop closure (TrackerSessionOptions::external_loop_closure). Whether the session uses it (loop
  // closure enabled and external), and whether the frontend is past its warm-up (snapshots before are
  // pointless).
  bool external_loop_closure() const;
  bool tracking() const;
  // loop_closure.apply_after_keyframes of the session's configuration (the external backend's timing rule).
  int loop_closure_apply_after_keyframes() const;
  // A snapshot of the current keyframes, with the images of those not in known_ids, with edges when asked.
  absl::StatusOr<BackendSnapshot> MakeBackendSnapshot(bool with_edges, bool final,
                                                      const std::set<int64_t>& known_ids) const;
  // Applies a backend output: counts its loops; after a PGBA, applies the corrections to the frontend and
  // queues a global map update.
  absl::Status ApplyBackendOutput(const BackendOutput& output);

  // Map updates queued since the last call.
  std::vector<MapUpdate> TakeMapUpdates();

  Trajectory FullTrajectory() const;
  Trajectory KeyframeTrajectory() const;
  TrackerSessionStats stats() const;
  // Host memory held for the session's frames and keyframes (an estimate, for per-session limits).
  int64_t memory_bytes() const;
  // Gives up the trajectory filler: frees the frames kept for it (Finish then keeps the online poses of
  // non-keyframes). For a session that reaches its memory limit.
  void DropRefinementFrames();

 private:
  struct State;
  explicit TrackerSession(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace hislam
