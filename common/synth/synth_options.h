// All options of a synthetic sequence, their validation and their YAML form.
//
// The YAML schema mirrors the structs: top-level seed / num_frames / jpeg_quality and the sections camera,
// scene, path, render and mesh (see deploy/config/synth_default.yaml, which documents every default). Loading
// a file overlays only the keys it contains; unknown keys are errors (typos must not silently fall back to
// defaults). A top-level `effective` section (written into scene.yaml with derived values) is ignored on
// load, so a written scene.yaml reproduces its sequence when passed back as a config.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "common/camera/pinhole_camera.h"
#include "common/synth/camera_path.h"
#include "common/synth/mesh_export.h"
#include "common/synth/raycaster.h"
#include "common/synth/scene.h"

namespace hislam {

struct SynthCameraOptions {
  int width = 640;         // image width (pixels)
  int height = 480;        // image height (pixels)
  double hfov_deg = 70.0;  // horizontal field of view (degrees), gives fx = fy when those are 0
  double fx = 0.0;         // focal lengths (pixels); 0 = from hfov_deg
  double fy = 0.0;
  double cx = 0.0;  // principal point (pixels, pixel centres at integers); 0 = image centre (w - 1) / 2
  double cy = 0.0;

  absl::Status Validate() const;
  // The pinhole calibration (no distortion) with derived values filled in.
  CameraCalibration Calibration() const;
};

struct SynthOptions {
  uint64_t seed = 1;      // one seed determines room, objects, textures, path phases, exposure and noise
  int num_frames = 300;   // frames over all loops; 0 = derived from path.speed_mps
  int jpeg_quality = 95;  // quality of results/frame%06d.jpg (1-100)
  SynthCameraOptions camera;
  SceneOptions scene;
  CameraPathOptions path;
  RenderOptions render;
  MeshExportOptions mesh;

  absl::Status Validate() const;
};

// Overlays the keys of a YAML document onto *options. `source` names the text in errors ("file:line:column").
absl::Status ApplySynthOptionsYaml(const std::string& yaml_text, const std::string& source,
                                   SynthOptions* options);
absl::Status LoadSynthOptionsYaml(const std::string& path, SynthOptions* options);

// The YAML form of all options, each key with its documentation as a comment. `effective`, when not empty, is
// written as the `effective:` section (derived values for the reader; ignored when loaded).
std::string SynthOptionsToYaml(const SynthOptions& options,
                               const std::vector<std::pair<std::string, std::string>>& effective = {});

}  // namespace hislam
