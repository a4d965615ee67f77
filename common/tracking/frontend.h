// The tracking frontend (HI-SLAM Sec. III-A, paper Eq. (1); DROID-SLAM's frontend loop) on the weight-free
// CorrelationMatcher:
//
//   every frame:   motion filter (features once, mean flow to the last keyframe) and, once initialised, a
//                  pose-only BA against the last keyframe, so that every frame gets a pose;
//   keyframes:     a frame whose flow exceeds the motion filter threshold is appended to the KeyframeBuffer
//                  (initial pose: its pose-only estimate; inverse depth: the last keyframe's median)
//                  and connected by temporal and proximity edges (FrameDistanceMatrix on the window); then
//                  `iterations` update steps { match all active window edges from the current
//                  reprojection -> targets, weights; DenseBundleAdjust (2 Gauss-Newton iterations) over the
//                  window }; the measurements go into the KeyframeGraph, edges leaving the window become
//                  inactive, and a redundant keyframe is dropped (DROID's rule, see FrontendOptions);
//   warm-up:       the first `warmup_keyframes` keyframes are collected without optimisation and then
//                  initialised together (a two-view start, then more update steps, first pose fixed,
//                  see FrontendOptions::two_view_init); the monocular scale is
//                  free, so afterwards the mean inverse depth is normalised to 1 and the translations are
//                  scaled accordingly (DROID does the same).
//
// Non-keyframes and removed keyframes keep their pose relative to a keyframe (the one they were tracked
// against, or the neighbour of a removed keyframe), so FullTrajectory() follows later keyframe refinement.
// Frames seen during the warm-up, before any depth existed, are interpolated between keyframes in time.
//
// Not thread-safe: one caller feeds frames in order.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/io/trajectory.h"
#include "common/priors/monocular_priors.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/dense_ba.h"
#include "common/tracking/frame_distance.h"
#include "common/tracking/frontend_stats.h"
#include "common/tracking/jdsa.h"
#include "common/tracking/keyframe_buffer.h"
#include "common/tracking/keyframe_graph.h"
#include "common/tracking/motion_filter.h"
#include "common/tracking/two_view_geometry.h"

namespace hislam {

struct FrontendOptions {
  MotionFilterOptions motion_filter;
  CorrelationMatcherOptions matcher;
  // Window, temporal radius, proximity threshold, NMS and factor cap of the graph (DROID: window 25,
  // radius 2, proximity 16, nms 1, 48 factors). Its device/dtype/depth size are set by the frontend.
  KeyframeGraphOptions graph;
  FrameDistanceOptions frame_distance;
  // BA of the update loop (DROID frontend: 2 iterations per step, lm 1e-4, ep 0.1). num_fixed_poses counts
  // from the first keyframe of the optimised window after the initialisation (default 1: that keyframe is
  // the gauge, as in DROID; 2 also holds the monocular scale). The initialisation always fixes one.
  DenseBaOptions ba;
  // Store the inverse-depth variance of the optimised keyframes after each keyframe's update (the
  // marginal of the BA Hessian, in the BA's scaled-information units: relative to DenseBaOptions::
  // weight_scale x confidence, so comparable between pixels and keyframes, not metric). Default true.
  bool compute_depth_variance = true;
  // Keyframe storage (device/dtype/size are set by the frontend).
  KeyframeBufferOptions buffer;

  // Joint depth and scale adjustment with the keyframes' monocular depth priors (HI-SLAM Eq. 2-3): when
  // keyframes of the optimised window have priors, every update step from jdsa_first_step on (0-based)
  // runs one JDSA call (poses fixed) after its BA; a new keyframe's last step always does (the demo's CPU
  // settings run only 2 steps per keyframe), the initialisation's and the final global BA's only from
  // jdsa_first_step on. Why not from the first step: HI-SLAM2 uses the prior from the 3rd
  // update iteration on, once the BA has pulled a new keyframe's depth near the scene (the JDSA starts each
  // prior's scale from the median ratio to that depth). Off: priors are stored and handed on (normals) but
  // the depth prior is not used.
  bool use_depth_priors = true;
  int jdsa_first_step = 2;
  JdsaOptions jdsa;

  // Once initialised, decide keyframes by the mean flow that the frame's tracked pose induces on the last
  // keyframe (its depth) instead of the matcher's confidence-weighted flow from the pixel grid; the
  // threshold is motion_filter.flow_threshold either way (1/8 pixels). Default true (see Track()).
  bool keyframe_by_induced_flow = true;
  // RefineFramePose starts a frame between two keyframes from the interpolation of their final poses
  // instead of its online estimate. Default true.
  bool refine_from_interpolation = true;
  // Passes (rematch from the current estimate + pose_only_iterations) of RefineFramePose. Default 3.
  // Measured (Augmented ICL-NUIM living room 1, 211 frames, 512x384, CPU): full ATE 18.2 mm with 1 pass
  // (frames between two keyframes 27 frames apart were 5-9 cm off: one match from the interpolated start
  // was not enough), 9.7 mm with 3; the pass costs about 0.3 s per frame on 2 CPU cores.
  int refine_passes = 3;
  // Keyframes RefineFramePose tracks a frame against: the two around it in time, then alternately the next
  // earlier and later ones (2-8). Default 4. Why: where keyframe removals leave the two around a frame 0.6-0.9
  // s apart, frames between them ended 9-13 cm off although both keyframes were within 7 mm (generated
  // two-lap room seed 5, every 3rd frame: full ATE 17.5 mm with 2, 11.9 mm with 4, 11.1 mm with 6; seed 11
  // 5.96 / 5.44 / 5.32 mm), at 1.5x (4) and 2.2x (6) the pass's time.
  int refine_keyframes = 4;
  // A frame refined against two keyframes (RefineFramePose) keeps its starting pose (the keyframes'
  // interpolation) unless at least this share of its 1/8-resolution pixels is matched with confidence (sum
  // over pixels of the mean coordinate weight, best of its two edges, over the pixel count). Default 0.05.
  // Measured (generated two-lap room, 320x240, every 3rd frame): a frame facing a texture-less wall close up
  // had 1.3 % support (typical 35-45 %) and its pose-only fit ended 44 cm off, which alone raised the full
  // ATE from 12.1 mm to 33.7 mm.
  double min_track_support = 0.05;
  // Final global BA (GlobalBundleAdjust; DROID runs its backend over all keyframes before filling in the
  // trajectory): update steps over every keyframe with the first fixed, edges from the temporal radius and
  // from frame distances below global_ba_proximity_threshold (1/8 pixels; DROID's backend 22) with NMS
  // radius global_ba_nms_radius (DROID 3), no factor cap. 0 steps disables. Default 8.
  int global_ba_steps = 8;
  double global_ba_proximity_threshold = 22.0;
  int64_t global_ba_nms_radius = 3;
  // Final global BA edges join keyframes at most this many indices apart; 0 = any. Edges across a revisit
  // are loop edges: over a whole sequence the final BA with unlimited proximity edges is DROID's backend and
  // closes loops by itself. Without the loop-closure backend the pipeline (ApplyLoopClosureSetting,
  // common/pipeline/slam_config.h) sets this below the loop detector's tau_temp. Default 0.
  int64_t global_ba_max_index_gap = 0;
  // Finish(last_frame) makes the last frame a keyframe when its flow to the last keyframe (1/8 pixels) is
  // above this. 0 disables. Default 1.0.
  double final_keyframe_flow = 1.0;
  // Keyframes collected before the joint initialisation. Default 8 (DROID: 8-12).
  int warmup_keyframes = 8;
  // Start the warm-up BA from a two-view solution (EstimateTwoViewGeometry) of the first warm-up keyframe
  // and the later one with the most parallax (their correspondences chained through the motion filter's
  // matches, then rematched directly): that pair's relative pose and the first keyframe's triangulated
  // depth; the other keyframes start inter-/extrapolated and are tracked against the first. When no pair
  // has the parallax (rotation only) or enough matches, the BA starts from identity poses and unit depth.
  // Default true. Measured (hislam_synth seed 11, 320x240, 300 frames): ATE 35 cm -> 7 mm.
  bool two_view_init = true;
  TwoViewOptions two_view;
  // Update steps (match + BA) of the initialisation. Default 8.
  int init_iterations = 8;
  // Edges of the initialisation: all pairs within this index distance. Default 3 (DROID).
  int init_radius = 3;
  // Update steps per new keyframe. Default 4.
  int iterations = 4;
  // Pose-only BA of a non-keyframe: Gauss-Newton iterations per match, and rematches from the current
  // reprojection after the motion filter's grid-initialised match. Defaults 4 and 1.
  int pose_only_iterations = 4;
  int pose_only_rematches = 1;
  // When the next keyframe has been optimised, the frames tracked since the previous keyframe are tracked
  // again against both keyframes (two edges each, rematched from the current reprojection), with these
  // passes of pose_only_iterations. Why: a frame's first estimate comes from the newest keyframe alone,
  // whose depth has seen only a few update steps; on the synthetic sequences that estimate lagged behind
  // the true motion by about half a frame step. 0 disables (frames keep their first estimate).
  int retrack_passes = 1;
  // Redundant keyframe removal (DROID): after the update, keyframe N-2 is dropped when the frame distance
  // (symmetric, 1/8 pixels) between its neighbours N-3 and N-1 is below this. Default 8.0 (= 2 x DROID's
  // keyframe_thresh 4.0, reference.md). 0 disables removal.
  double keyframe_removal_threshold = 8.0;
  // Active edges updated more often than this are retired (made inactive). Default 25 (DROID).
  int max_edge_age = 25;
  // Also use inactive edges within the window as fixed factors in the BA (DROID's use_inactive). Default
  // true.
  bool use_inactive_edges = true;
  torch::Device device = torch::kCPU;
  torch::ScalarType dtype = torch::kFloat32;  // float32 or float64

  absl::Status Validate() const;
};

enum class TrackingState { kInitializing, kTracking };
const char* TrackingStateName(TrackingState state);

struct TrackResult {
  int64_t frame_index = -1;  // index of the input frame (0, 1, ...)
  bool is_keyframe = false;  // became a keyframe (it may be removed later as redundant)
  Se3d world_from_camera;    // current estimate (identity-based during the warm-up)
  TrackingState state = TrackingState::kInitializing;
  // Flow to the last keyframe (1/8 pixels) the keyframe decision used: the motion filter's during the
  // warm-up, the pose-induced flow afterwards (FrontendOptions::keyframe_by_induced_flow).
  double mean_flow = 0.0;
  double flow_weight = 0.0;  // total confidence behind mean_flow (sum of per-pixel weights)
};

// Monocular priors of the frame being tracked, at tracking resolution (the image's size): called only when
// the frame becomes a keyframe, so that a prior network runs once per keyframe, not per frame.
using PriorSource = std::function<absl::StatusOr<MonocularPriors>()>;

// What the loop-closure backend reads of the frontend, taken at one moment (Frontend::Snapshot): copies of
// the keyframe states, so that the frontend can go on while the backend works on them. Indices are the
// keyframes' positions in the snapshot (== buffer indices at that moment).
struct FrontendSnapshot {
  int64_t correction_version = 0;  // Frontend::correction_version() when taken
  std::vector<int64_t> ids;        // keyframe ids
  std::vector<int64_t> timestamps_ns;
  torch::Tensor camera_from_world;  // [N, 7] (copy)
  torch::Tensor inverse_depths;     // [N, h, w] (copy)
  torch::Tensor intrinsics8;        // [4] of the 1/8 grid
  // The matcher's features per keyframe; the tensors are shared, never written after creation.
  std::vector<FrameFeatures> features;
  // With edges: one edge per directed keyframe pair of the graph, active or inactive (the active one, else
  // the most recently retired), with its last targets and weights (copies).
  std::vector<int64_t> edge_ii, edge_jj;
  torch::Tensor edge_targets, edge_weights;  // [E, h, w, 2]
};

class Frontend {
 public:
  // calibration: at tracking resolution (width, height multiples of 8, no distortion: undistort first).
  static absl::StatusOr<std::unique_ptr<Frontend>> Create(const FrontendOptions& options,
                                                          const CameraCalibration& calibration);

  // One frame at tracking resolution (calibration size), timestamps strictly increasing.
  // InvalidArgument for a wrong image size or non-increasing timestamp; errors of the components are
  // passed on (the frontend stays usable: the frame is then not recorded).
  // priors (optional): the frame's monocular priors, fetched if it becomes a keyframe (see PriorSource).
  absl::StatusOr<TrackResult> Track(int64_t timestamp_ns, const RgbImage& image,
                                    const PriorSource& priors = nullptr);

  // Bundle adjustment over all current keyframes (FrontendOptions::global_ba_*), for the end of a sequence
  // (hislam_run calls it before RefineFramePose unless disabled): the sliding window only ever optimised 25
  // keyframes together. Frames keep their poses relative to their keyframes. OK without effect before the
  // initialisation or with fewer than 3 keyframes.
  absl::Status GlobalBundleAdjust();

  // End of the sequence. last_frame (optional) is the image of the last tracked frame: when it is not a
  // keyframe and its flow to the last keyframe exceeds FrontendOptions::final_keyframe_flow it becomes one,
  // so that the frames after the last keyframe are not left to extrapolation (measured on Augmented
  // ICL-NUIM, 100 frames at 320x240: the frames after the last keyframe drifted to 15 cm). Then a warm-up
  // that never completed (fewer than warmup_keyframes keyframes, at least 3) is initialised from the
  // keyframes there are, so that a short clip still gets poses, and GlobalBundleAdjust() runs.
  // hislam_run calls it after the last frame.
  // last_priors: the last frame's priors, as for Track().
  absl::Status Finish(const RgbImage* last_frame = nullptr, const PriorSource& last_priors = nullptr);

  // Second pass (DROID's trajectory filler): tracks an already tracked frame again against the two current
  // keyframes around it in time, with their final depths, starting from its current pose. Call it for the
  // frames after the whole sequence has been tracked (hislam_run does, unless --no-refine); it replaces the
  // online estimate in FullTrajectory(). Why: online, a frame is tracked against keyframes whose depth
  // has seen few updates and which may later be dropped as redundant, and its pose then follows the dropped
  // keyframe's immature relative pose. NotFound for a timestamp that was not tracked; keyframes are
  // left unchanged.
  absl::Status RefineFramePose(int64_t timestamp_ns, const RgbImage& image);

  // A copy of the state the loop-closure backend needs (edges only when with_edges: they are the large part).
  absl::StatusOr<FrontendSnapshot> Snapshot(bool with_edges) const;

  // Applies a global correction (the loop-closure backend's Sim(3) PGBA result, computed on a snapshot):
  // new_world_from_old_world[k] is D = T_new T_old^-1 of keyframe ids[k] (ids increasing). Every current
  // keyframe takes the correction of its own id or, when it is not listed (added after the snapshot, or
  // between listed ones), of the nearest listed id before it: world_from_camera <- D world_from_camera (the
  // rigid part; the scale of D multiplies the depths, so inverse depths are divided by it and variances by
  // its square). Frames and removed keyframes stored relative to a keyframe keep their relative rotation and
  // have their relative translation scaled the same way. Why deltas rather than the PGBA's poses: the
  // frontend kept optimising its window while the backend ran. InvalidArgument (nothing changed) for
  // mismatched sizes, unordered ids, non-finite corrections or non-positive scales.
  absl::Status ApplyWorldCorrections(const std::vector<int64_t>& ids,
                                     const std::vector<Sim3d>& new_world_from_old_world);
  // Number of ApplyWorldCorrections() calls that changed the state.
  int64_t correction_version() const { return correction_version_; }
  // ApplyWorldCorrections for a backend result computed on a snapshot taken at snapshot_correction_version
  // (FrontendSnapshot::correction_version). A result computed before another correction was applied would
  // apply that one again on top of it: it is dropped (false, nothing changed), and the next PGBA starts
  // from the corrected poses. True when applied; errors as ApplyWorldCorrections.
  absl::StatusOr<bool> ApplyWorldCorrectionsIfCurrent(int64_t snapshot_correction_version,
                                                      const std::vector<int64_t>& ids,
                                                      const std::vector<Sim3d>& new_world_from_old_world);

  // world_from_camera of every input frame (TUM-ready), with the current keyframe estimates.
  Trajectory FullTrajectory() const;
  // world_from_camera of the current keyframes.
  Trajectory KeyframeTrajectory() const;

  int64_t num_keyframes() const { return buffer_.size(); }
  int64_t num_frames() const { return static_cast<int64_t>(frames_.size()); }
  TrackingState state() const {
    return initialized_ ? TrackingState::kTracking : TrackingState::kInitializing;
  }
  const FrontendStats& stats() const { return stats_; }
  const KeyframeBuffer& buffer() const { return buffer_; }
  const KeyframeGraph& graph() const { return graph_; }
  const FrontendOptions& options() const { return options_; }

 private:
  // How a frame's pose is obtained from the keyframes.
  struct FrameRecord {
    int64_t timestamp_ns = 0;
    // Id of the reference keyframe, -1: interpolate between keyframes by time (warm-up frames).
    int64_t reference_id = -1;
    Se3d camera_from_reference;  // frame_from_keyframe (identity for the keyframe itself)
  };

  Frontend(const FrontendOptions& options, const CameraCalibration& calibration, KeyframeBuffer buffer,
           KeyframeGraph graph, std::unique_ptr<CorrelationMatcher> matcher, MotionFilter filter);

  // InvalidArgument unless the image has the calibration's size and a matching RGB buffer.
  absl::Status CheckImage(const RgbImage& image, const char* caller) const;
  absl::StatusOr<TrackResult> TrackImpl(int64_t timestamp_ns, const torch::Tensor& image);
  // Mean flow (1/8 pixels) that moving from the last keyframe to camera_from_world [7] induces on the
  // keyframe's pixels with its depth.
  absl::StatusOr<double> InducedFlow(const torch::Tensor& camera_from_world) const;
  // `passes` rounds of { match the problem's edges from the current reprojection (skipped in the first round
  // unless match_first: the problem's targets are used), pose-only BA of free_poses }.
  absl::Status PoseOnlyPasses(const std::vector<const FrameFeatures*>& features,
                              const std::vector<int64_t>& free_poses, int passes, bool match_first,
                              DenseBaProblem* problem, DenseBaState* state);
  // Pose-only BA of a frame against the last keyframe; camera_from_world [7] in/out.
  absl::Status TrackPose(const MotionCheck& check, torch::Tensor* camera_from_world);
  absl::Status AddKeyframe(int64_t timestamp_ns, const torch::Tensor& image, MotionCheck check,
                           const torch::Tensor& camera_from_world);
  absl::Status Initialize();
  // A tracked frame becomes a keyframe: appended, connected, the window updated, the frames since the
  // previous keyframe re-tracked, a redundant keyframe removed. Returns the new keyframe's id.
  absl::StatusOr<int64_t> InsertKeyframe(int64_t timestamp_ns, const torch::Tensor& image, MotionCheck check,
                                         const torch::Tensor& camera_from_world);
  absl::Status PromoteLastFrame(const RgbImage& image);
  // Poses and depths of the warm-up keyframes from the two-view geometry of the first and last (see
  // FrontendOptions::two_view_init); FailedPrecondition leaves them untouched.
  absl::Status InitializeFromTwoViews();
  absl::Status AddEdgesForNewKeyframe();
  // `steps` update steps over the keyframes [begin, size()), the first num_fixed_poses of them fixed; steps
  // from jdsa_from_step on (0-based) also run the JDSA where the window has depth priors.
  absl::Status UpdateLoop(int64_t begin, int steps, int num_fixed_poses, int jdsa_from_step);
  // The same on the edges of `graph` (the frontend's own, or GlobalBundleAdjust's).
  absl::Status UpdateLoopOnGraph(KeyframeGraph* graph, int64_t begin, int steps, int num_fixed_poses,
                                 int jdsa_from_step);
  absl::Status MaybeRemoveKeyframe();
  // Tracks the pending frames against the last two keyframes and clears them.
  absl::Status RetrackPendingFrames();
  struct PendingFrame;
  // Pose-only BA of frames against `keyframes` (buffer indices, at least one), `passes` rematches; the frames'
  // records then refer to keyframes[0]. A frame whose best edge has under min_support of its pixels matched
  // with confidence keeps its starting pose.
  absl::Status TrackAgainstKeyframes(const std::vector<int64_t>& keyframes, int passes, double min_support,
                                     std::vector<PendingFrame>* frames);
  absl::Status NormalizeScale();
  // The current frame's priors (current_priors_) converted for the buffer; leaves `input` without priors
  // when there are none or they fail (counted in the stats).
  void AttachPriors(KeyframeInput* input);
  // One JDSA call on a window's BA problem (poses fixed) when it has depth priors; JDSA's prior information
  // is folded into the variances when `update_variance`.
  absl::Status RunJdsa(const DenseBaProblem& problem, int64_t begin, DenseBaState* state,
                       const torch::Tensor& depth_variances, bool update_variance);
  // world_from_camera of one frame from its record; `keyframes` is KeyframeTrajectory() (for warm-up frames).
  Se3d FrameWorldFromCamera(const FrameRecord& record, const Trajectory& keyframes) const;
  // Pose of a keyframe id, following removed keyframes to their references.
  absl::StatusOr<Se3d> KeyframeCameraFromWorld(int64_t id) const;
  torch::TensorOptions FloatOptions() const;

  FrontendOptions options_;
  CameraCalibration calibration_;
  torch::Tensor intrinsics_;   // [4] at tracking resolution
  torch::Tensor intrinsics8_;  // [4] at 1/8
  KeyframeBuffer buffer_;
  KeyframeGraph graph_;
  std::unique_ptr<CorrelationMatcher> matcher_;
  MotionFilter filter_;
  std::vector<FrameFeatures> keyframe_features_;  // parallel to buffer_
  std::vector<FrameRecord> frames_;
  // Frames tracked since the last keyframe (indices into frames_, their features and current pose),
  // tracked again once the next keyframe exists (FrontendOptions::retrack_passes).
  struct PendingFrame {
    size_t record = 0;
    FrameFeatures features;
    torch::Tensor camera_from_world;  // [7]
  };
  std::vector<PendingFrame> pending_;
  // Removed keyframe id -> (reference keyframe id, removed_from_reference).
  std::vector<std::pair<int64_t, std::pair<int64_t, Se3d>>> removed_;
  // Warm-up only: the motion filter's match of keyframe k - 1 into keyframe k (index k; entry 0 empty).
  std::vector<MatchResult> warmup_matches_;
  MatchResult previous_match_;            // match of the previous frame against the last keyframe (its start)
  torch::Tensor last_camera_from_world_;  // [7] pose of the previous frame (initial guess)
  bool initialized_ = false;
  PriorSource current_priors_;  // set during Track() / Finish()
  int64_t correction_version_ = 0;
  FrontendStats stats_;
};

}  // namespace hislam
