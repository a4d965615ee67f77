// A synthetic sequence in memory: the scene, the camera path, the per-frame ground truth and a renderer.
//
// Built from SynthOptions in a fixed order, each step drawing from its own random stream of the seed:
// room extents -> camera path (inside the room) -> objects (clear of the path) and textures. Rendering frame
// i is a pure function of the options and i, so frames can be rendered in any order or in parallel and are
// identical byte for byte across runs and thread counts.
#pragma once

#include <cstdint>
#include <memory>

#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/io/mesh.h"
#include "common/io/trajectory.h"
#include "common/synth/camera_path.h"
#include "common/synth/raycaster.h"
#include "common/synth/scene.h"
#include "common/synth/synth_options.h"

namespace hislam {

struct SynthFrame {
  int index = 0;
  int64_t timestamp_ns = 0;  // index / fps
  RgbImage rgb;
  DepthImage depth;        // z in the camera frame (m)
  Se3d world_from_camera;  // ground truth
};

class SyntheticSequence {
 public:
  // Validates the options and builds the scene (texture baking takes about a second at 5 mm texels).
  static absl::StatusOr<std::unique_ptr<SyntheticSequence>> Create(const SynthOptions& options);

  SyntheticSequence(const SyntheticSequence&) = delete;
  SyntheticSequence& operator=(const SyntheticSequence&) = delete;

  // Effective options: num_frames is resolved when it was derived from path.speed_mps.
  const SynthOptions& options() const { return options_; }
  int num_frames() const { return options_.num_frames; }
  const CameraCalibration& calibration() const { return calibration_; }
  const Scene& scene() const { return scene_; }
  const CameraPath& path() const { return path_; }
  const Raycaster& raycaster() const { return *raycaster_; }
  // Ground-truth world_from_camera poses with timestamps, one per frame.
  const Trajectory& trajectory() const { return trajectory_; }
  // Camera speed (m/s) and distance between consecutive frames (m).
  double speed_mps() const;
  double frame_spacing_m() const { return path_.length_m() / options_.num_frames; }
  // Per-frame exposure gain (1 without exposure change and brightness 1).
  double ExposureGain(int index) const;

  // Renders frame `index` in [0, num_frames); `parallel` uses all cores for this one frame.
  absl::StatusOr<SynthFrame> RenderFrame(int index, bool parallel = true) const;
  TriangleMesh GroundTruthMesh() const { return ExportSceneMesh(scene_, options_.mesh); }

 private:
  SyntheticSequence(const SynthOptions& options, CameraPath path)
      : options_(options), path_(std::move(path)) {}

  SynthOptions options_;
  CameraCalibration calibration_;
  CameraPath path_;
  Scene scene_;
  std::unique_ptr<Raycaster> raycaster_;
  Trajectory trajectory_;
  double exposure_phase_ = 0.0;
  uint64_t noise_seed_ = 0;
};

}  // namespace hislam
