// Writes a synthetic sequence to disk in the Replica layout (as rendered by iMAP / NICE-SLAM), plus TUM
// ground truth, the calibration, the ground-truth mesh and the effective options:
//
//   results/frame%06d.jpg   RGB, JPEG quality SynthOptions::jpeg_quality (95)
//   results/depth%06d.png   16-bit depth, 6553.5 units per metre (z in the camera frame), 0 = invalid
//   traj.txt                world_from_camera (camera-to-world) 4x4, row-major, 16 numbers per line
//   groundtruth.txt         TUM: timestamp tx ty tz qx qy qz qw (world_from_camera, seconds)
//   calib.txt               fx fy cx cy
//   mesh.ply                ground-truth triangle mesh (binary PLY, vertex colours = albedo, normals)
//   scene.yaml              effective options (+ derived values); pass it as --config to reproduce the
//   sequence
#pragma once

#include <string>

#include "absl/status/status.h"
#include "common/synth/sequence.h"
#include "common/synth/synth_options.h"

namespace hislam {

constexpr double kReplicaDepthUnitsPerMeter = 6553.5;

std::string ReplicaRgbPath(const std::string& out_dir, int index);    // out_dir/results/frame%06d.jpg
std::string ReplicaDepthPath(const std::string& out_dir, int index);  // out_dir/results/depth%06d.png

// Result of GenerateSequence / WriteSequence; num_frames == 0 means "not run".
struct SynthSummary {
  int num_frames = 0;
  int width = 0;
  int height = 0;
  int num_objects = 0;
  int num_textureless_surfaces = 0;  // room surfaces and object surfaces
  double path_length_m = 0.0;
  double speed_mps = 0.0;
  double scene_seconds = 0.0;      // validation, path, object placement, texture baking
  double frames_seconds = 0.0;     // rendering and encoding/writing all frames (parallel over frames)
  double total_seconds = 0.0;      // everything, including mesh.ply and the text files
  double frames_per_second = 0.0;  // num_frames / total_seconds
  std::string out_dir;
};

// Writes every frame and file of an existing sequence (frames rendered in parallel, one per core). Files of
// an earlier run are overwritten; out_dir must not hold a longer sequence (FailedPrecondition), whose extra
// frames would not match the new traj.txt.
absl::Status WriteSequence(const SyntheticSequence& sequence, const std::string& out_dir,
                           SynthSummary* summary);

// Builds the sequence from options and writes it; *summary (optional) receives sizes and timings.
absl::Status GenerateSequence(const SynthOptions& options, const std::string& out_dir, SynthSummary* summary);

}  // namespace hislam
