// The YAML configuration of a SLAM session (deploy/config/tracker_default.yaml lists every key with its
// default and source): frontend, resize, mapper, loop closure and prior settings, read into the components'
// Options structs. Shared by hislam_run and the services, so that a key means the same everywhere.
#pragma once

#include <torch/types.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/loop_closure.h"
#include "common/backend/loop_closure_worker.h"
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
  // loop_closure.apply_after_keyframes (LoopClosureWorkerOptions): when the threaded backend's outputs apply.
  int loop_closure_apply_after_keyframes = LoopClosureWorkerOptions().apply_after_keyframes;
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

// Without the loop-closure backend no edge may join keyframes a revisit apart (at least tau_temp,
// loop_closure.min_index_gap), the final global BA's included (FrontendOptions::global_ba_max_index_gap):
// otherwise a run "without loop closure" would still close loops through the final BA's proximity edges.
// Sets the gap to tau_temp - 1 when loop closure is off and the configuration left it at 0. With loop
// closure on the final BA keeps unlimited proximity edges: measured on the generated two-lap rooms (every
// 3rd frame), limiting them too left the loops to the PGBA alone and raised the full ATE from 6.0 to 12.5 mm
// (seed 11) and from 7.1-10.7 to 703 mm (seed 5).
void ApplyLoopClosureSetting(SlamConfig* config);

}  // namespace hislam
