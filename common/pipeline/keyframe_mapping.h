// Feeds the neural map (common/mapping/neural_map.h) from the tracker's keyframe states (in hislam_run and in
// the mapper service, which gets the same states over gRPC), or from ground truth for evaluation (--poses gt
// / --depth gt, the paper's GT-pose rows).
//
// Sources. Poses and depths come independently from the tracker or the dataset's ground truth:
//   - tracker poses and tracker depths: the monocular map has no metric scale; the map works in units fixed
//     at the first keyframes so that their median depth is nominal_median_depth_m (the field's metric
//     settings, truncation 10 cm and 4 cm cells, assume a room-sized scene);
//   - ground-truth poses and depths: no tracker is needed; a frame becomes a keyframe when the mean flow that
//     its ground-truth motion induces on the last keyframe's 1/8 grid exceeds the tracker's d_flow (the
//     same rule as the tracker's, on exact geometry);
//   - one of each: the tracker's keyframe trajectory is Sim(3)-aligned to the ground truth of the same
//     frames (Umeyama, refreshed at every keyframe) and its depths and poses are brought into metres with it.
// The map is re-fed every keyframe's latest pose and depth after each new keyframe, then runs the online
// schedule (10 iterations per new keyframe).
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/io/mesh.h"
#include "common/mapping/depth_consistency.h"
#include "common/mapping/neural_map.h"
#include "common/tracking/frontend.h"

namespace hislam {

struct KeyframeMappingOptions {
  NeuralMapOptions map;
  bool ground_truth_poses = false;
  bool ground_truth_depth = false;
  // Map units for tracker-only input (see the file comment). Default 2 m (a room seen from its middle).
  double nominal_median_depth_m = 2.0;
  // Keyframe rule for ground-truth input: mean induced flow at 1/8 resolution, pixels (the tracker's d_flow).
  double flow_threshold = 2.4;
  // Tracker depths whose BA variance exceeds this multiple of the keyframe's median variance are not mapped
  // (texture-less or barely observed pixels, whose inverse depth the BA leaves near its start). 0: keep all.
  double max_relative_depth_variance = 4.0;
  // ... except where the keyframe has a JDSA-aligned depth prior that agrees with the depth within this
  // relative difference (0: no exception). Why: a texture-less pixel's BA variance stays high even when the
  // JDSA has placed it on the prior (the prior's information alpha is small next to a matched pixel's), so
  // the variance rule alone would drop exactly the depths the prior recovered.
  double prior_agreement = 0.05;
  // Tracker depths that the neighbouring keyframes do not confirm are not mapped either
  // (common/mapping/depth_consistency.h; min_consistent_views 0 maps them all). Ground-truth depths are
  // never filtered.
  DepthConsistencyOptions depth_consistency;
  // Extra iterations over all keyframes after the last frame, before meshing. Default 0 (online only).
  int final_iterations = 0;
};

struct KeyframeMappingSummary {
  int64_t keyframes = 0;
  int64_t iterations = 0;
  double mapping_seconds = 0.0;
  double mesh_seconds = 0.0;
  // Rendered depth at the final keyframe poses against the dataset's depth (metres, after the map-to-metric
  // scale when the map is not metric); negative when there is no ground-truth depth.
  double rendered_depth_l1_m = -1.0;
  int64_t rendered_depth_pixels = 0;
  // gt_world_from_map: the similarity from map to ground-truth world (identity for ground-truth poses), valid
  // when ground-truth poses exist for at least three keyframes.
  std::optional<Sim3d> gt_from_map;
};

class KeyframeMapping {
 public:
  // calibration: tracking resolution (the frontend's).
  static absl::StatusOr<std::unique_ptr<KeyframeMapping>> Create(const KeyframeMappingOptions& options,
                                                                 const CameraCalibration& calibration,
                                                                 torch::Device device);

  bool needs_tracker() const { return !(options_.ground_truth_poses && options_.ground_truth_depth); }

  // After the frontend tracked a frame (tracker mode). Ground truth of the frame (at tracking resolution),
  // when the dataset has it, is kept for keyframes. FailedPrecondition when a ground-truth source is asked
  // for and the frame lacks it.
  absl::Status OnTrackedFrame(const Frontend& frontend, const TrackResult& result, int64_t timestamp_ns,
                              const std::optional<DepthImage>& gt_depth, const std::optional<Se3d>& gt_pose);
  // After the frontend applied a global update (the loop-closure backend's PGBA corrections, tracker mode):
  // every keyframe's latest pose and depth go to the map as one global update, which owes the map
  // iterations_after_global_update iterations (paper Sec. III-C: 50), run here. Nothing happens before
  // the first keyframe was mapped.
  absl::Status OnGlobalUpdate(const Frontend& frontend);

  // The same from the keyframe states alone (the mapper service has no frontend): `states` are all current
  // keyframes of a tracking frontend (Frontend::buffer().ToKeyframeStates()); keyframes missing from them
  // leave the map. OnKeyframes after a new keyframe, OnGlobalUpdateStates after a global update.
  absl::Status OnKeyframes(const std::vector<KeyframeState>& states);
  absl::Status OnGlobalUpdateStates(const std::vector<KeyframeState>& states);
  // Final sync from the states (may be empty: no sync), final iterations, mesh and evaluation numbers.
  absl::StatusOr<TriangleMesh> FinishStates(const std::vector<KeyframeState>* states,
                                            KeyframeMappingSummary* summary);
  // The current map as a mesh (no final iterations), for a mesh pulled while the sequence goes on.
  absl::StatusOr<TriangleMesh> ExtractMesh() const;
  // The same in two steps (NeuralMap::SnapshotForMeshing, then hislam::ExtractMesh(snapshot)), so that the
  // mesh can be extracted while mapping goes on.
  absl::StatusOr<MeshSnapshot> SnapshotForMeshing() const;
  // Ground-truth mode: the frame with its ground truth (required).
  absl::Status OnGroundTruthFrame(int64_t timestamp_ns, const RgbImage& image, const DepthImage& depth,
                                  const Se3d& world_from_camera);
  // Final sync (tracker mode), final iterations, then the mesh and the evaluation numbers.
  absl::StatusOr<TriangleMesh> Finish(const Frontend* frontend, KeyframeMappingSummary* summary);

  const NeuralMap& map() const { return *map_; }
  // Tracker-only input: map units per tracker unit (the map works at a nominal metric scale), known after
  // the first keyframes; 1 for ground-truth input.
  std::optional<double> map_units_per_tracker_unit() const;
  double mapping_seconds() const { return mapping_seconds_; }
  // Updates from keyframe states (Sync: depth filters, map upserts) and the time they took, apart from the
  // iterations that mapping_seconds counts. Every update counts, also the first ones that return before the
  // map's scale (or ground-truth alignment) is known.
  int64_t syncs() const { return syncs_; }
  double sync_seconds() const { return sync_seconds_; }

 private:
  struct GroundTruth {
    DepthImage depth;  // empty when unknown
    std::optional<Se3d> world_from_camera;
  };
  KeyframeMapping(const KeyframeMappingOptions& options, const CameraCalibration& calibration)
      : options_(options), calibration_(calibration) {}
  // Upserts every keyframe of the frontend (and removes those it dropped); their map poses go to `poses`
  // when given.
  absl::Status Sync(const std::vector<KeyframeState>& states,
                    std::vector<std::pair<int64_t, Se3d>>* poses = nullptr);
  // Zeroes the tracker depths (keyframes at the given indices, in buffer order) that fail the
  // multi-view consistency check.
  absl::Status DropInconsistentDepths(const std::vector<size_t>& tracker_depth,
                                      std::vector<MapKeyframe>* keyframes) const;
  absl::StatusOr<double> GroundTruthInducedFlow(const DepthImage& last_depth, const Se3d& last_pose,
                                                const Se3d& pose) const;
  absl::Status RunSchedule();

  KeyframeMappingOptions options_;
  CameraCalibration calibration_;
  std::unique_ptr<NeuralMap> map_;
  std::map<int64_t, GroundTruth> ground_truth_;  // by keyframe timestamp
  std::map<int64_t, int64_t> id_to_timestamp_;
  std::optional<double> tracker_scale_;   // tracker-only: map units per tracker unit
  std::optional<Sim3d> gt_from_tracker_;  // mixed sources
  int64_t gt_keyframes_ = 0;
  std::optional<std::pair<DepthImage, Se3d>> last_gt_keyframe_;
  double mapping_seconds_ = 0.0;
  int64_t syncs_ = 0;
  double sync_seconds_ = 0.0;
};

}  // namespace hislam
