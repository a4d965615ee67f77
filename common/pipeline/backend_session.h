// The loop-closure backend (common/backend/loop_closure.h, paper Sec. III-B) behind a torch-free interface,
// for the backend service (services/backend): it takes plain snapshots of a tracker session's frontend
// (BackendSnapshot, made by TrackerSession) and answers with the loops found and, after a PGBA, one Sim(3)
// correction per keyframe (D = T_new T_old^-1) for Frontend::ApplyWorldCorrections. Keyframe images travel
// once: the backend computes the matcher's features from them itself (the same deterministic matcher as the
// frontend's) and keeps them by keyframe id.
//
// Not thread-safe: the service serialises calls per session.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/sim3.h"

namespace hislam {

// A frontend snapshot in plain arrays (FrontendSnapshot without tensors). Row-major float32.
struct BackendSnapshot {
  int64_t correction_version = 0;
  std::vector<int64_t> ids, timestamps_ns;  // N keyframes, buffer order
  std::vector<float> camera_from_world;     // N x 7 (tx ty tz qx qy qz qw)
  int depth_width = 0, depth_height = 0;
  std::vector<float> inverse_depths;   // N x h x w
  std::array<float, 4> intrinsics8{};  // fx fy cx cy of the 1/8 grid
  // Images (tracking resolution) of keyframes the backend has not seen; it keeps what it computed from them.
  std::map<int64_t, RgbImage> images;
  // With edges: one per directed keyframe pair (indices into the N keyframes) with its last targets and
  // weights, E x h x w x 2 each.
  bool with_edges = false;
  std::vector<int64_t> edge_ii, edge_jj;
  std::vector<float> edge_targets, edge_weights;
  bool final = false;  // end of the sequence: search the newest keyframes too
};

struct BackendLoop {
  int64_t query_id = 0, match_id = 0;
  double flow_distance = 0.0, rotation_deg = 0.0;
  double forward_mean_weight = 0.0, backward_mean_weight = 0.0;
};

struct BackendPgba {
  int64_t num_keyframes = 0, num_loop_edges = 0, num_factors = 0;
  double reprojection_cost_before = 0.0, reprojection_cost_after = 0.0;
  int iterations = 0;
  double seconds = 0.0;
};

struct BackendOutput {
  int64_t queries = 0, candidates = 0;
  std::vector<BackendLoop> accepted;
  std::optional<BackendPgba> pgba;
  std::vector<int64_t> correction_ids;  // increasing, with corrections[k] for correction_ids[k]
  std::vector<Sim3d> corrections;
  int64_t snapshot_correction_version = 0;
  bool wants_edges = false;  // a PGBA is due: the next snapshot should carry the edges
};

struct BackendSessionOptions {
  std::vector<std::string> config_paths;  // YAML: the loop_closure section and the matcher settings
  std::string config_overrides;
  std::string device = "cpu";
};

class BackendSession {
 public:
  // tracking_calibration: the keyframe images' (TrackerSession::tracking_calibration()).
  static absl::StatusOr<std::unique_ptr<BackendSession>> Create(
      const BackendSessionOptions& options, const CameraCalibration& tracking_calibration);
  ~BackendSession();

  // InvalidArgument for inconsistent sizes, a keyframe whose image was never sent or an image of the wrong
  // size (nothing changes then); errors of the loop closure are passed on.
  absl::StatusOr<BackendOutput> Process(const BackendSnapshot& snapshot);
  // Keyframes whose features the backend holds (their images need not be sent again).
  const std::set<int64_t>& known_ids() const;
  int64_t num_loop_pairs() const;

 private:
  struct State;
  explicit BackendSession(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace hislam
