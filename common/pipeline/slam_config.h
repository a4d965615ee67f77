// The YAML configuration of a SLAM session (deploy/config/tracker_default.yaml lists every key with its
// default and source): frontend, resize, mapper, loop closure and prior settings, read into the components'
// Options structs. Shared by hislam_run and the services, so that a key means the same everywhere.
#pragma once

#include <torch/types.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/loop_closure.h"
#include "common/camera/image_resize.h"
#include "common/pipeline/keyframe_mapping.h"
#include "common/priors/monocular_priors.h"
#include "common/priors/prior_model.h"
#include "common/tracking/frontend.h"

namespace hislam {

struct SlamConfig {
  FrontendOptions frontend;
  ResizeOptions resize;
  KeyframeMappingOptions mapping;
  bool loop_closure = true;  // loop_closure.enabled
  // Run the backend in the frontend's thread after every keyframe (reproducible) instead of beside it.
  bool loop_closure_synchronous = false;
  LoopClosureOptions loops;
  PriorFolderOptions prior_folder;  // how --priors DIR is read
  PriorModelOptions prior_model;    // how --prior-model FILE is run
};

// Reads one YAML file over `config` (keys it does not name keep their values; later files override earlier
// ones). InvalidArgument naming the file and line for an unknown key or a bad value.
absl::Status LoadConfig(const std::string& path, SlamConfig* config);
// The same from YAML text (a session's config overrides); `origin` names it in errors.
absl::Status LoadConfigText(const std::string& text, const std::string& origin, SlamConfig* config);

// "cpu", "cuda" or "cuda:N"; FailedPrecondition for CUDA in a build or on a machine without it.
absl::StatusOr<torch::Device> ParseDevice(const std::string& text);

// Keyframes a revisit apart (at least tau_temp, loop_closure.min_index_gap) are joined only by the
// loop-closure backend's verified loop edges (its PGBA), never by the final global BA's unverified proximity
// edges (FrontendOptions::global_ba_max_index_gap): without the backend the final BA would close loops by
// itself, and with it, unverified long-range edges chosen greedily from the current poses dragged a weakly
// attached block of keyframes into a wrong minimum (generated two-lap room, seed 5, every 3rd frame: the last
// 4 keyframes 0.5-0.66 m off, keyframe ATE 230 mm, in 2 of 5 runs). Sets the gap to tau_temp - 1 when the
// configuration left it at 0.
void ApplyLoopClosureSetting(SlamConfig* config);

}  // namespace hislam
