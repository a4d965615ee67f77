#include "common/synth/sequence.h"

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"
#include "common/synth/random.h"

namespace hislam {
namespace {
constexpr uint64_t kExposureStream = 5;
constexpr uint64_t kNoiseStream = 6;
// Path samples for the object clearance check are at most this far apart (m).
constexpr double kKeepClearSpacingM = 0.02;
}  // namespace

absl::StatusOr<std::unique_ptr<SyntheticSequence>> SyntheticSequence::Create(const SynthOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const Eigen::AlignedBox3d room, SampleRoom(options.scene, options.seed));
  ASSIGN_OR_RETURN(CameraPath path, CameraPath::Create(options.path, room, options.seed));
  std::unique_ptr<SyntheticSequence> sequence(new SyntheticSequence(options, std::move(path)));
  SyntheticSequence& s = *sequence;
  if (s.options_.num_frames == 0) {
    s.options_.num_frames = s.path_.FramesForSpeed(options.path.speed_mps);
    s.options_.path.speed_mps = 0.0;  // the effective options hold the resolved frame count instead
  }
  s.calibration_ = options.camera.Calibration();
  ASSIGN_OR_RETURN(s.scene_, GenerateScene(options.scene, options.seed, room,
                                           s.path_.SamplePositions(kKeepClearSpacingM)));
  s.raycaster_ = std::make_unique<Raycaster>(s.scene_, options.render);
  s.trajectory_ = s.path_.FrameTrajectory(s.options_.num_frames);
  Random exposure(StreamSeed(options.seed, kExposureStream));
  s.exposure_phase_ = exposure.Uniform(0.0, 6.283185307179586);
  s.noise_seed_ = StreamSeed(options.seed, kNoiseStream);
  return sequence;
}

double SyntheticSequence::speed_mps() const { return frame_spacing_m() * options_.path.fps; }

double SyntheticSequence::ExposureGain(int index) const {
  return hislam::ExposureGain(options_.render, index / options_.path.fps, exposure_phase_);
}

absl::StatusOr<SynthFrame> SyntheticSequence::RenderFrame(int index, bool parallel) const {
  if (index < 0 || index >= options_.num_frames) {
    return absl::OutOfRangeError(
        absl::StrCat("SyntheticSequence: frame ", index, " is outside [0, ", options_.num_frames, ")"));
  }
  SynthFrame frame;
  frame.index = index;
  frame.timestamp_ns = trajectory_[index].timestamp_ns;
  frame.world_from_camera = trajectory_[index].world_from_camera;
  raycaster_->Render(calibration_, frame.world_from_camera, ExposureGain(index),
                     Mix64(noise_seed_ + static_cast<uint64_t>(index)), parallel, &frame.rgb, &frame.depth);
  return frame;
}

}  // namespace hislam
