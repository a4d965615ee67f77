// Relative-pose factors from inactive frontend edges (paper Sec. III-B, the relative-pose term of Eq. 6,
// following BAMF-SLAM): when an edge (i, j) leaves the frontend's sliding window, its last dense targets and
// weights were refined many times; with the depths of i taken as right, the same reprojection error as the
// dense BA (Eq. 1) is minimised over the relative pose alone, and the pose's covariance follows the
// adjustment-theory formula of the paper,
//     Sigma_rel = (J dT - r)^T Sigma (J dT - r) (J^T Sigma J)^-1,
// with J, r and dT the Jacobian, the residuals and the update of the last iteration, Sigma the (robust)
// per-coordinate weights. The paper's formula does not divide the weighted residual sum by the redundancy
// (observations - 6) as the textbook a-posteriori variance factor does; `divide_by_redundancy` does.
//
// The factor is returned in the pose graph's convention (sim3_pose_graph.h): nodes are world_from_camera,
// the measurement is camera_i_from_camera_j with scale 1, and its information is the inverse of Sigma_rel
// for [v; omega] (the graph's residual of the j side is, to first order, minus the left perturbation of
// camera_j_from_world that the dense BA uses). The pair's fit says nothing about the relative scale of
// the two keyframes' depths (the measurement has scale 1), yet the frontend optimised those depths jointly,
// so they ARE consistent: "relative scale 1" is a measurement. Its information (the scale row) is
// scale_information_from_rotation times the mean of the rotation rows' information, at least
// min_scale_information; optionally
// (scale_information_from_translation) at least what a scale change costs through the translation's length,
// |t|^2 (unit t)^T Lambda_v (unit t). Why not leave the scale to the translations of the two directions: for
// the short baselines of neighbouring keyframes their lengths hardly fix it, and on a generated two-lap room
// (320x240, no final global BA) the PGBA then moved single keyframes' scales by up to a factor 4 and doubled
// the ATE. The price: a drift made exactly of consistent depth scalings (PgbaTest: 32 cm, 25 % scale over 24
// keyframes) is spread over the chain instead of removed exactly; left after the PGBA with a factor of 1 /
// 1e-2 / 1e-3 / 1e-4: 15 cm / 4.7 cm / 6.4 mm / 0.7 mm and 24.7 / 7.4 / 0.95 / 0.1 % scale. Default 1e-3:
// with it a 1.39 log-scale jump (the factor 4 above) costs what a 2.5 degree rotation error would.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/sim3_pose_graph.h"
#include "common/tracking/dense_ba.h"

namespace hislam {

struct RelativePoseFactorOptions {
  // Motion-only BA of the pair (depths fixed). More iterations than the frontend's 4: the pose starts from
  // the current estimate but the edge's targets may have moved since.
  DenseBaOptions ba = [] {
    DenseBaOptions o;
    o.iterations = 8;
    return o;
  }();
  // Fewer valid weighted residual coordinates than this: no factor (FailedPrecondition). >= 7.
  int64_t min_observations = 64;
  bool divide_by_redundancy = false;    // see the file comment
  double min_scale_information = 1e-6;  // floor of the scale row's information; >= 0
  bool scale_information_from_translation = false;  // see the file comment
  double scale_information_from_rotation = 1e-3;    // see the file comment; >= 0 (0: off)

  absl::Status Validate() const;
};

struct RelativePoseFactorResult {
  RelativeSim3Factor factor;               // i, j: the keyframe indices passed in
  Eigen::Matrix<double, 6, 6> covariance;  // Sigma_rel of [v; omega]
  int64_t observations = 0;                // weighted residual coordinates
  double weighted_residual = 0.0;          // (J dT - r)^T Sigma (J dT - r)
};

// Batched over E edges (one motion-only BA with a fixed and a free pose per edge; the per-pixel work runs on
// the tensors' device, only the 6x6 systems go to the host): intrinsics [4] of the 1/8 grid; inverse_depths_i
// [E, h, w] (each edge's source depths); targets, weights [E, h, w, 2] (the edges' last ones);
// camera_i_from_world, camera_j_from_world [E, 7] (current estimates: the start of the adjustment); ii, jj
// the keyframe indices the factors name. One entry per edge: the result, or FailedPrecondition for an edge
// with too few valid residuals or a singular normal matrix (the others are unaffected). InvalidArgument
// (for the whole call) for bad shapes or options.
absl::StatusOr<std::vector<absl::StatusOr<RelativePoseFactorResult>>> EstimateRelativePoseFactors(
    const torch::Tensor& intrinsics, const torch::Tensor& inverse_depths_i, const torch::Tensor& targets,
    const torch::Tensor& weights, const torch::Tensor& camera_i_from_world,
    const torch::Tensor& camera_j_from_world, const std::vector<int64_t>& ii, const std::vector<int64_t>& jj,
    const RelativePoseFactorOptions& options = {});

// One edge: inverse_depth_i [h, w], targets and weights [h, w, 2], poses [7]; errors as above.
absl::StatusOr<RelativePoseFactorResult> EstimateRelativePoseFactor(
    const torch::Tensor& intrinsics, const torch::Tensor& inverse_depth_i, const torch::Tensor& targets,
    const torch::Tensor& weights, const torch::Tensor& camera_i_from_world,
    const torch::Tensor& camera_j_from_world, int64_t i, int64_t j,
    const RelativePoseFactorOptions& options = {});

}  // namespace hislam
